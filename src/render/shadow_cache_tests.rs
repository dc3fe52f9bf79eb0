//! Tests of the shadow cascades' cache (src/render/shadow_cache.rs), kept apart for length.

use super::*;

fn sun(elevation_deg: f64, azimuth_deg: f64) -> DVec3 {
    crate::sun::SunPosition { azimuth_deg, elevation_deg }.direction()
}

fn is_whole(job: &ShadowJob) -> bool {
    job.rect == [0, 0, SHADOW_SIZE, SHADOW_SIZE] && job.clears_layer
}

#[test]
fn a_camera_that_stays_draws_its_map_once() {
    let mut c = CascadeCache::default();
    let key = CascadeKey::wanted(DVec3::new(1.0e4, 2.0e4, 900.0), sun(40.0, 200.0), 2400.0, 4400.0);
    let first = c.advance(&key, &key, 8).unwrap();
    assert!(is_whole(&first), "nothing to sample yet: the whole map at once");
    for _ in 0..100 {
        assert!(c.advance(&key, &key, 8).is_none());
    }
    assert_eq!(c.front(), Some((first.layer, key)));
}

#[test]
fn crossing_a_step_scrolls_the_map_by_the_strip_it_gains() {
    let mut c = CascadeCache::default();
    let s = sun(40.0, 200.0);
    let basis = view_basis(s);
    // 150 m steps of 64 texels.
    let at = |right: f64, up: f64| CascadeKey::wanted(DVec3::new(0.0, 0.0, 900.0) + basis.right * right + basis.up * up, s, 2400.0, 4400.0);
    let old = c.advance(&at(0.0, 0.0), &at(0.0, 0.0), 8).unwrap();
    assert!(c.advance(&at(10.0, 0.0), &at(10.0, 0.0), 8).is_none(), "10 m does not move the map");
    let n = SHADOW_SIZE;
    // A step right: the 64 columns on the right, drawn into the map sampled.
    let job = c.advance(&at(150.0, 0.0), &at(150.0, 0.0), 8).unwrap();
    assert_eq!((job.layer, job.rect, job.clears_layer), (old.layer, [n - 64, 0, 64, n], false));
    assert!(c.front().unwrap().1.serves(&at(150.0, 0.0)));
    assert!(c.advance(&at(150.0, 0.0), &at(150.0, 0.0), 8).is_none());
    // Two steps down: 128 rows at the bottom.
    let job = c.advance(&at(150.0, -300.0), &at(150.0, -300.0), 8).unwrap();
    assert_eq!(job.rect, [0, n - 128, n, 128]);
    // A step back left and one up: one axis a frame, the farther first.
    let job = c.advance(&at(0.0, -150.0), &at(0.0, -150.0), 8).unwrap();
    assert_eq!(job.rect, [0, 0, 64, n]);
    let job = c.advance(&at(0.0, -150.0), &at(0.0, -150.0), 8).unwrap();
    assert_eq!(job.rect, [0, 0, n, 64]);
    assert!(c.front().unwrap().1.serves(&at(0.0, -150.0)));
    let (x, y) = old.key.texel_offset();
    assert_eq!(c.front().unwrap().1.texel_offset(), (x, (y + 64) % n), "back one step below where it began");
    // Five steps at once is a jump: a new map.
    assert!(is_whole(&c.advance(&at(750.0, 0.0), &at(750.0, 0.0), 8).unwrap()));
}

#[test]
fn a_turning_sun_draws_a_successor_in_bands_while_the_map_keeps_scrolling() {
    let s = |k: u32| sun(40.0 + 0.02 * f64::from(k), 200.0);
    let basis = view_basis(s(0));
    let key = |k: u32, right: f64| CascadeKey::wanted(DVec3::new(0.0, 0.0, 900.0) + basis.right * right, s(k), 600.0, 4400.0);
    let mut c = CascadeCache::default();
    c.advance(&key(0, 0.0), &key(0, 0.0), 8);
    // The sun turns past its tolerance: band 0 of 8 into the other layer.
    let tol = key(0, 0.0).sun_tolerance().to_degrees();
    let turned = (1.5 * tol / 0.02).ceil() as u32;
    let (front, _) = c.front().unwrap();
    let job = c.advance(&key(turned, 0.0), &key(turned, 0.0), 8).unwrap();
    assert_eq!((job.layer, job.rect[1], job.clears_layer), (1 - front, 0, true));
    // The camera crosses a step: the front scrolls, and the bands go on the next frame.
    let job = c.advance(&key(turned, 40.0), &key(turned, 40.0), 8).unwrap();
    assert_eq!((job.layer, job.rect), (front, [SHADOW_SIZE - 64, 0, 64, SHADOW_SIZE]));
    let mut bands = 1;
    for k in 0..7 {
        let job = c.advance(&key(turned, 40.0), &key(turned, 40.0), 8).unwrap();
        assert_eq!((job.layer, job.rect[1], job.clears_layer), (1 - front, (bands * SHADOW_SIZE) / 8, false), "band {k}");
        bands += 1;
    }
    let (layer, held) = c.front().unwrap();
    assert_eq!(layer, 1 - front, "the successor swapped in after its last band");
    assert!(held.covers(&key(turned, 40.0)));
}

#[test]
fn a_camera_moving_fast_keeps_up_and_never_redraws_at_once() {
    // 600 m maps (37.5 m steps) with the camera flying 8.8 m a frame (528 m/s) and the sun
    // turning a quarter of a degree a second, as in the demo.
    let per_frame = DVec3::new(6.0, -6.4, 0.0);
    let at = |k: u32| {
        let s = sun(40.0 - 0.25 * f64::from(k) / 60.0, 200.0 + 0.1 * f64::from(k) / 60.0);
        CascadeKey::wanted(DVec3::new(0.0, 0.0, 900.0) + per_frame * f64::from(k), s, 600.0, 4400.0)
    };
    let mut c = CascadeCache::default();
    let (mut whole, mut strips, mut swaps) = (0, 0, 0);
    for k in 0..600 {
        let wanted = at(k);
        let bands = wanted.refresh_bands(per_frame, 12);
        assert_eq!(bands, 10, "56.25 m of lead and a 37.5 m step at most: 10 bands of 8.8 m");
        let before = c.front().map(|(l, _)| l);
        if let Some(job) = c.advance(&wanted, &wanted.ahead(per_frame, bands), bands) {
            whole += usize::from(is_whole(&job));
            strips += usize::from(!is_whole(&job) && Some(job.layer) == before);
        }
        let (layer, front) = c.front().unwrap();
        swaps += usize::from(before.is_some_and(|b| b != layer));
        assert!(front.covers(&wanted), "frame {k}: the map sampled covers the frame");
    }
    assert_eq!(whole, 1, "only the first frame draws a whole map");
    assert!(strips > 100, "the map scrolled {strips} times");
    assert!(swaps >= 2, "successors for the turning sun swapped in {swaps} times");
    // The lead stops where a map still covers the frame.
    let far = at(0).ahead(per_frame * 100.0, 8);
    assert!(far.covers(&at(0)) && (far.seen_from - at(0).seen_from).length() <= 1.5 * 37.5 + 1e-9);
    assert_eq!(at(0).ahead(DVec3::ZERO, 8), at(0));
    assert_eq!(at(0).refresh_bands(DVec3::ZERO, 8), 8, "a camera at rest: the most bands");
    assert_eq!(at(0).refresh_bands(per_frame * 100.0, 8), 1);
}

#[test]
fn a_jump_or_a_new_sun_redraws_at_once_and_small_sun_moves_wait() {
    let mut c = CascadeCache::default();
    let key = |e: f64, x: f64| CascadeKey::wanted(DVec3::new(x, 0.0, 900.0), sun(e, 200.0), 300.0, 4400.0);
    c.advance(&key(40.0, 0.0), &key(40.0, 0.0), 4);
    assert!(c.advance(&key(40.0001, 0.0), &key(40.0001, 0.0), 4).is_none(), "a ten-thousandth of a degree moves no shadow");
    assert!(is_whole(&c.advance(&key(40.0, 5_000.0), &key(40.0, 5_000.0), 4).unwrap()), "far from the old map");
    assert!(is_whole(&c.advance(&key(45.0, 5_000.0), &key(45.0, 5_000.0), 4).unwrap()), "the sun jumped");
    // A small turn past the tolerance is a refresh in bands.
    let tol = key(45.0, 5_000.0).sun_tolerance().to_degrees();
    let job = c.advance(&key(45.0 + 1.5 * tol, 5_000.0), &key(45.0 + 1.5 * tol, 5_000.0), 4).unwrap();
    assert_eq!(job, ShadowJob::band(job.layer, job.key, 0, 4));
}

#[test]
fn lower_casters_let_the_sun_turn_farther_before_a_refresh() {
    let key = |e: f64| CascadeKey::wanted(DVec3::new(0.0, 0.0, 900.0), sun(e, 200.0), 600.0, 4400.0);
    let (tall, low) = (key(40.0), key(40.0).casting_up_to(20.0));
    assert!((low.sun_tolerance() / tall.sun_tolerance() - 2.0).abs() < 1e-12);
    let turned = 40.0 + 1.5 * tall.sun_tolerance().to_degrees();
    assert!(!tall.serves(&key(turned)), "40 m casters: a refresh");
    assert!(low.serves(&key(turned).casting_up_to(20.0)), "20 m casters: the map still serves");
    assert_eq!(key(40.0).casting_up_to(0.0).tallest_m, 1.0, "no trees: a metre");
}

#[test]
fn the_map_is_centred_near_the_camera_and_points_at_the_sun() {
    let camera = DVec3::new(1.0e5, 2.0e5, 900.0);
    let l = sun(40.0, 200.0);
    let key = CascadeKey::wanted(camera, l, 2000.0, 5000.0);
    let m = key.view_proj(camera);
    let centre = m.project_point3(DVec3::ZERO);
    // Within half a step (62.5 m of a 2000 m map) of the centre, and mid-depth within a
    // quarter of the depth step.
    assert!(centre.x.abs() <= 0.0625 + 1e-9 && centre.y.abs() <= 0.0625 + 1e-9, "{centre}");
    assert!((centre.z - 0.5).abs() <= 0.125 * 0.5 + 1e-9, "{centre}");
    assert!(m.project_point3(l * 100.0).z < centre.z, "towards the sun is nearer it");
    assert!(CascadeKey::wanted(DVec3::ZERO, sun(0.0, 90.0), 1000.0, 3000.0).view_proj(DVec3::ZERO).is_finite());
}

#[test]
fn the_same_world_point_lands_on_the_same_texel_from_anywhere_in_the_step() {
    let l = sun(35.0, 120.0);
    let a = DVec3::new(10.0, 20.0, 900.0);
    let b = DVec3::new(41.3, 7.9, 905.0);
    let key = CascadeKey::wanted(a, l, 2048.0, 5000.0);
    assert!(key.serves(&CascadeKey::wanted(b, l, 2048.0, 5000.0)));
    let p = DVec3::new(150.0, -80.0, 300.0);
    let (pa, pb) = (key.view_proj(a).project_point3(p - a), key.view_proj(b).project_point3(p - b));
    assert!((pa - pb).length() < 1e-9, "{pa} {pb}");
}

#[test]
fn the_footprint_lies_where_the_sun_casts_the_map_on_the_ground() {
    // The sun in the west, 45° up: the map around a camera 500 m up falls 500 m east of
    // it on flat ground at 0, stretched √2 east-west.
    let key = CascadeKey::wanted(DVec3::new(0.0, 0.0, 500.0), sun(45.0, 270.0), 300.0, 4000.0);
    let (lo, hi) = key.ground_box(0.0, 0.0);
    let centre = (lo + hi) * 0.5;
    assert!((centre.x - 500.0).abs() < 25.0 && centre.y.abs() < 25.0 && centre.z == 0.0, "{centre}");
    let size = hi - lo;
    assert!((size.x - 300.0 * 2f64.sqrt()).abs() < 1.0 && (size.y - 300.0).abs() < 1.0, "{size}");
}
