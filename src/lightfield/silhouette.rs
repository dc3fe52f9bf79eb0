//! Where a view's mip levels can read as tree, in the view's plane: the box of the covered
//! texels (`silhouette_extent`), which the near trees' fitted cards extrude, and the tapered
//! card over two adjacent levels (`TaperedCard`), on which distant billboards and their shadow
//! casters are drawn.
//!
//! Coordinates are the view's right and up axes in its plane with the bounding radius 1; row 0
//! of a level is its top. A bilinear sample reads the texels whose centres lie within one texel
//! of it, so a texel at column x, row y can make a sample read as tree anywhere in the square
//! [x − ½, x + 1½] × [y − ½, y + 1½] of texel edges (its *reach*): a sample outside every
//! covered texel's reach mixes only texels below the cut, so it is below the cut too. The boxes
//! grow each covered texel by its whole reach; the tapered cards follow the filter itself
//! (`ReadableRows`), which reaches the cut well inside it.

use bytemuck::{Pod, Zeroable};

/// The lowest coverage any mip level counts as tree: `alpha_cut` falls from 0.5 at level 0
/// to 0.15 from level 4 on. In 8-bit levels, rounded down.
pub(crate) const LOWEST_ALPHA_CUT: u8 = 38;

/// Where one mip level of one view (`side`² RGBA8 texels) can read as tree: the range of its
/// texels' reach with coverage at or above `LOWEST_ALPHA_CUT`, (right_min, right_max, up_min,
/// up_max), clamped to the square. Nothing at the cut gives an empty extent (min > max).
pub fn silhouette_extent(color: &[u8], side: usize) -> [f32; 4] {
    let (mut x0, mut x1, mut y0, mut y1) = (side, 0, side, 0);
    for (k, texel) in color.chunks_exact(4).enumerate() {
        if texel[3] >= LOWEST_ALPHA_CUT {
            let (x, y) = (k % side, k / side);
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x + 1), y0.min(y), y1.max(y + 1));
        }
    }
    if x0 >= x1 {
        return [1.0, -1.0, 1.0, -1.0];
    }
    let at = |t: f32| plane_at(t, side);
    let (x0, x1, y0, y1) = (x0 as f32 - 0.5, x1 as f32 + 0.5, y0 as f32 - 0.5, y1 as f32 + 0.5);
    [at(x0), at(x1), -at(y1), -at(y0)]
}

/// Texel edge coordinate `t` of a level `side` texels across, in the plane (clamped to the
/// square: nothing outside it is ever read).
fn plane_at(t: f32, side: usize) -> f32 {
    (2.0 * t / side as f32 - 1.0).clamp(-1.0, 1.0)
}

/// Coverage above which a texel counts as tree at mip level `lod`, falling from 0.5 at level 0
/// to 0.15 from level 4 on. Keep in sync with `alpha_cut` in shaders/reconstruct.inc.wgsl.
pub fn alpha_cut(lod: f32) -> f32 {
    0.5 + (0.15 - 0.5) * (lod / 4.0).clamp(0.0, 1.0)
}

/// Slack for the GPU's filtering: its weights and texel coordinates are fixed point, so a
/// sample may read a little over the exact bilinear mix. Coverage this far under the cut and
/// points this far (in texels) outside the region still count.
const FILTER_SLACK: f32 = 1.0 / 64.0;

/// Where one level's bilinear-filtered coverage can reach a cut, in bands of its rows: each
/// band's range of up and the range of right that holds every point of the band whose
/// filtered coverage is at or over the cut, in the plane. Between two rows of texel centres the
/// filter mixes the rows linearly, so a point between two sampled rows reads at most the larger
/// of what the two read at its column: the band between them needs only their two ranges.
/// Along a sampled row the filter is exact: linear between the texel centres, constant beyond
/// the outermost (the sampler clamps to the edge).
pub struct ReadableRows {
    /// Each band's (up low, up high, right low, right high).
    bands: Vec<[f32; 4]>,
}

impl ReadableRows {
    /// The region of a level of `side`² RGBA8 texels (row 0 at the top) whose filtered
    /// coverage reaches `cut`.
    pub fn of(color: &[u8], side: usize, cut: f32) -> Self {
        let alpha = |x: usize, y: usize| f32::from(color[4 * (y * side + x) + 3]) / 255.0;
        let cut = cut - FILTER_SLACK;
        // Rows sampled between the texel centres' rows: finer on coarse levels, where a texel
        // spans many pixels.
        let per_texel = (32 / side).clamp(1, 8);
        let rows = (side - 1) * per_texel + 1;
        let mut profile = vec![0.0f32; side];
        let ranges: Vec<(f32, Option<(f32, f32)>)> = (0..rows)
            .map(|k| {
                let (j, f) = (k / per_texel, (k % per_texel) as f32 / per_texel as f32);
                let below = (j + 1).min(side - 1);
                for (x, p) in profile.iter_mut().enumerate() {
                    *p = alpha(x, j) + (alpha(x, below) - alpha(x, j)) * f;
                }
                (j as f32 + 0.5 + f, reach_along_row(&profile, cut))
            })
            .collect();
        // Bands between sampled rows, and from the outermost rows to the edges, where the
        // filter holds the outermost row's values.
        let mut bands = Vec::new();
        let to_plane = |x: f32| (2.0 * x / side as f32 - 1.0).clamp(-1.0, 1.0);
        let mut push = |y0: f32, y1: f32, a: Option<(f32, f32)>, b: Option<(f32, f32)>| {
            let merged = match (a, b) {
                (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
                (a, b) => a.or(b),
            };
            if let Some((x0, x1)) = merged {
                let pad = FILTER_SLACK;
                bands.push([-to_plane(y1 + pad), -to_plane(y0 - pad), to_plane(x0 - pad), to_plane(x1 + pad)]);
            }
        };
        push(0.0, 0.5, ranges[0].1, None);
        for pair in ranges.windows(2) {
            push(pair[0].0, pair[1].0, pair[0].1, pair[1].1);
        }
        push(side as f32 - 0.5, side as f32, ranges[rows - 1].1, None);
        ReadableRows { bands }
    }

    /// The corners of each band's range, in the plane: the left ones (x, up) with `left`,
    /// else the right ones. A convex card holding these holds the whole region.
    fn outer_corners(&self, left: bool) -> impl Iterator<Item = (f32, f32)> + '_ {
        self.bands.iter().flat_map(move |&[y0, y1, x0, x1]| {
            let x = if left { x0 } else { x1 };
            [(x, y0), (x, y1)]
        })
    }
}

/// Along one row of filtered coverage (`profile`, at the texel centres), the first and last
/// point (in texel edges) where it reaches `cut`: linear between the centres, constant beyond
/// the outermost; None where it never does.
fn reach_along_row(profile: &[f32], cut: f32) -> Option<(f32, f32)> {
    let first = profile.iter().position(|&a| a >= cut)?;
    let last = profile.iter().rposition(|&a| a >= cut)?;
    let left = if first == 0 {
        0.0
    } else {
        let (a, b) = (profile[first - 1], profile[first]);
        first as f32 - 0.5 + (cut - a) / (b - a)
    };
    let right = if last + 1 == profile.len() {
        profile.len() as f32
    } else {
        let (a, b) = (profile[last], profile[last + 1]);
        last as f32 + 0.5 + (a - cut) / (a - b)
    };
    Some((left, right))
}

/// A distant billboard's card for a view read at a mip level or the next (`whole_level` picks
/// one per pixel): a trapezoid in the view's plane holding where both levels' filtered
/// coverage reaches the cut, so every pixel the billboard can show lies on it. Its bottom edge
/// lies at up = `y[0]` and runs right from `x[0]` to `x[1]`, its top edge at `y[1]` from `x[2]`
/// to `x[3]`. A conifer's silhouette is near a triangle, so its card is well under the box's
/// area, and a software rasteriser pays for the box's empty corners as much as for the tree.
/// Empty (zero area, every value 0) when neither level holds tree. Keep in sync with
/// `TaperedCard` in shaders/lightfield.inc.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct TaperedCard {
    /// Right: the bottom edge's left and right ends, then the top edge's.
    pub x: [f32; 4],
    /// Up: the bottom edge's, the top edge's, and two unused (the GPU's 16-byte rows).
    pub y: [f32; 4],
}

impl TaperedCard {
    /// The card of the union of `levels`' regions: their rows' span, with each side the line
    /// between its two ends (within the square) that leaves the least area outside it while
    /// every band's corners stay on its inner side.
    pub fn fit(levels: &[&ReadableRows]) -> Self {
        let left: Vec<(f32, f32)> = levels.iter().flat_map(|l| l.outer_corners(true)).collect();
        let right: Vec<(f32, f32)> = levels.iter().flat_map(|l| l.outer_corners(false)).collect();
        if left.is_empty() {
            return TaperedCard::zeroed();
        }
        let (y0, y1) = left.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
        let x0 = left.iter().fold(f32::MAX, |m, p| m.min(p.0));
        let x1 = right.iter().fold(f32::MIN, |m, p| m.max(p.0));
        let (l_bottom, l_top) = tightest_side(&left, x0, y0, y1);
        // The right side is the left side's fit mirrored: x → −x.
        let mirrored: Vec<(f32, f32)> = right.iter().map(|&(x, y)| (-x, y)).collect();
        let (r_bottom, r_top) = tightest_side(&mirrored, -x1, y0, y1);
        TaperedCard { x: [l_bottom, -r_bottom, l_top, -r_top], y: [y0, y1, 0.0, 0.0] }
    }

    /// Whether plane point (x, y) lies on the card.
    pub fn holds(&self, x: f32, y: f32) -> bool {
        let [y0, y1, ..] = self.y;
        if y < y0 || y > y1 {
            return false;
        }
        let t = if y1 > y0 { (y - y0) / (y1 - y0) } else { 0.0 };
        let left = self.x[0] + (self.x[2] - self.x[0]) * t;
        let right = self.x[1] + (self.x[3] - self.x[1]) * t;
        // The GPU interpolates the edges; a few ulps of slack for the test of a corner on them.
        x >= left - 1e-5 && x <= right + 1e-5
    }

    /// The card's area in the plane (the square's is 4).
    pub fn area(&self) -> f32 {
        0.5 * ((self.x[1] - self.x[0]) + (self.x[3] - self.x[2])) * (self.y[1] - self.y[0])
    }
}

/// The left side of a card whose rows run from `y0` to `y1`, over a box of the regions whose
/// left side is at `x0`: its x at the bottom (a) and at the top (b), both within the square,
/// with every point of `corners` (x, y) on its right, and a + b (so the area the side cuts
/// off) the largest. The ends may lie left of the box: a base wider than the box's lets a
/// conifer's sides lean in. Each point asks (1 − t)·a + t·b ≤ x at t = (y − y0) / (y1 − y0),
/// so for a given a the largest b is a minimum of lines in a, falling as a grows; a + b(a) is
/// concave, and it is searched over the a that leave b within the square. The box's own side
/// (a = b = x0) always qualifies, and what the search finds is checked against every point,
/// falling back to it.
fn tightest_side(corners: &[(f32, f32)], x0: f32, y0: f32, y1: f32) -> (f32, f32) {
    let span = y1 - y0;
    if span <= 0.0 {
        return (x0, x0);
    }
    let largest_b = |a: f32| {
        corners.iter().fold(1.0f32, |b, &(x, y)| {
            let t = (y - y0) / span;
            if t > 1e-6 { b.min((x - (1.0 - t) * a) / t) } else if x < a { f32::MIN } else { b }
        })
    };
    // The largest a whose b stays in the square: bisection, b falling as a grows.
    let (mut lo, mut hi) = (-1.0f32, 1.0f32);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if largest_b(mid) >= -1.0 { lo = mid } else { hi = mid }
    }
    let a_max = lo;
    // The best a: ternary search of the concave a + b(a) over [-1, a_max].
    let (mut lo, mut hi) = (-1.0f32, a_max);
    for _ in 0..60 {
        let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
        if m1 + largest_b(m1) < m2 + largest_b(m2) { lo = m1 } else { hi = m2 }
    }
    let a = lo;
    let b = largest_b(a);
    // Rounding of the constraints' division: keep the side only if every point is on its right.
    let holds = corners.iter().all(|&(x, y)| {
        let t = (y - y0) / span;
        (1.0 - t) * a + t * b <= x + 1e-6
    });
    if holds && b >= -1.0 && a + b > 2.0 * x0 { (a, b) } else { (x0, x0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_silhouette_extent_bounds_the_covered_texels_in_the_views_plane() {
        // 4×4 (texels 0.5 wide), covered at column 1 of row 0 (the top) and column 2 of row 1:
        // right from -0.5 (the left edge of column 1) to 0.5, up from 0.0 (the bottom of row 1)
        // to 1.0, each grown by half a texel (0.25), and clamped to the square.
        let mut color = vec![0u8; 4 * 16];
        color[4 + 3] = 255;
        color[4 * (4 + 2) + 3] = LOWEST_ALPHA_CUT;
        assert_eq!(silhouette_extent(&color, 4), [-0.75, 0.75, -0.25, 1.0]);
        // Colour without coverage counts for nothing; a fully covered view spans the square.
        let mut empty = vec![0u8; 4 * 16];
        empty[0] = 255;
        let e = silhouette_extent(&empty, 4);
        assert!(e[0] > e[1] && e[2] > e[3], "{e:?}");
        assert_eq!(silhouette_extent(&[255u8; 4 * 16], 4), [-1.0, 1.0, -1.0, 1.0]);
        // Coverage below the lowest cut (0.15) never reads as tree at any level: not counted.
        let mut faint = vec![0u8; 4 * 16];
        faint[4 * 5 + 3] = LOWEST_ALPHA_CUT - 1;
        let e = silhouette_extent(&faint, 4);
        assert!(e[0] > e[1], "{e:?}");
    }

    /// A level `side` texels across with coverage `alpha(column, row)`.
    fn level(side: usize, alpha: impl Fn(usize, usize) -> u8) -> Vec<u8> {
        let mut color = vec![0u8; 4 * side * side];
        for y in 0..side {
            for x in 0..side {
                color[4 * (y * side + x) + 3] = alpha(x, y);
            }
        }
        color
    }

    /// The level's coverage filtered as the GPU's sampler does it (bilinear between texel
    /// centres, clamped to the edge) at texel point (x, y).
    fn filtered(color: &[u8], side: usize, x: f32, y: f32) -> f32 {
        let at = |i: i32, j: i32| {
            let (i, j) = (i.clamp(0, side as i32 - 1) as usize, j.clamp(0, side as i32 - 1) as usize);
            f32::from(color[4 * (j * side + i) + 3]) / 255.0
        };
        let (u, v) = (x - 0.5, y - 0.5);
        let (i, j) = (u.floor() as i32, v.floor() as i32);
        let (fu, fv) = (u - u.floor(), v - v.floor());
        let top = at(i, j) + (at(i + 1, j) - at(i, j)) * fu;
        let bottom = at(i, j + 1) + (at(i + 1, j + 1) - at(i, j + 1)) * fu;
        top + (bottom - top) * fv
    }

    /// Every point of the square, sampled every 1/16 texel, whose filtered coverage of some
    /// level reaches `cut` lies on the card.
    fn assert_holds_what_reads_as_tree(card: &TaperedCard, levels: &[(&[u8], usize)], cut: f32) {
        for &(color, side) in levels {
            let steps = 16 * side;
            for sy in 0..=steps {
                for sx in 0..=steps {
                    let (x, y) = (sx as f32 / 16.0, sy as f32 / 16.0);
                    if filtered(color, side, x, y) >= cut {
                        let (px, py) = (2.0 * x / side as f32 - 1.0, 1.0 - 2.0 * y / side as f32);
                        assert!(card.holds(px, py), "texel point ({x}, {y}) of {side}² reads as tree off the card {card:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn a_conifers_card_holds_its_silhouette_on_about_half_the_box() {
        // A triangle, apex at the top, as wide as half the square at its base: row y of 32
        // covers |x − 15.5| ≤ y / 4.
        let side = 32;
        let inside = |x: usize, y: usize, w: f32| if (x as f32 - 15.5).abs() <= y as f32 * w { 255 } else { 0 };
        let cone = level(side, |x, y| inside(x, y, 0.25));
        let card = TaperedCard::fit(&[&ReadableRows::of(&cone, side, 0.15)]);
        assert_holds_what_reads_as_tree(&card, &[(&cone, side)], 0.15);
        // Against the box of the covered texels' whole reach (a texel's bilinear footprint), the
        // billboards' cards before: a triangle is half its box, and its filtered edge adds a
        // little.
        let e = silhouette_extent(&cone, side);
        let box_area = (e[1] - e[0]) * (e[3] - e[2]);
        let slack = 2.0 * FILTER_SLACK / side as f32;
        assert!(card.y[0] >= e[2] - slack && card.y[1] <= e[3] + slack, "within the box's rows: {card:?} {e:?}");
        assert!(card.area() < 0.65 * box_area, "card {} against the box's {box_area}: {card:?}", card.area());
        // Its top edge is narrow, its bottom edge at least the box's width.
        assert!(card.x[3] - card.x[2] < 0.25 * (e[1] - e[0]), "{card:?}");
        assert!(card.x[1] - card.x[0] >= e[1] - e[0], "{card:?}");
        // A silhouette as wide as the square at its base leaves no room to lean in: the
        // square's sides.
        let wide = level(side, |x, y| inside(x, y, 0.5));
        let card = TaperedCard::fit(&[&ReadableRows::of(&wide, side, 0.15)]);
        assert_holds_what_reads_as_tree(&card, &[(&wide, side)], 0.15);
        assert_eq!([card.x[0], card.x[2], card.x[1], card.x[3]], [-1.0, -1.0, 1.0, 1.0], "{card:?}");
    }

    #[test]
    fn a_card_holds_both_levels_it_is_read_at_and_never_leaves_the_square() {
        // A level and the next coarser one (its 2×2 mean), of shapes with soft edges, that fill
        // the square's corners, leave holes, or are a single texel, at the cuts of levels 0 to
        // 4.
        let shapes: [&dyn Fn(usize, usize, usize) -> u8; 5] = [
            &|x, y, s| (255.0 * (1.0 - ((x as f32 - s as f32 / 2.0).hypot(y as f32 - s as f32 / 2.0) / (0.45 * s as f32)).powi(4)).max(0.0)) as u8,
            &|x, y, s| if x + y >= s / 2 && x < s - 1 { 255 } else { 0 },
            &|x, y, _| ((x * 7 + y * 13) % 5 * 60) as u8,
            &|x, y, s| if x == s / 3 && y == s - 1 { 200 } else { 0 },
            &|_, _, _| 255,
        ];
        for shape in shapes {
            let fine = level(16, |x, y| shape(x, y, 16));
            let coarse = level(8, |x, y| ((0..4).map(|k| u32::from(shape(2 * x + k % 2, 2 * y + k / 2, 16))).sum::<u32>() / 4) as u8);
            for lod in 0..=4 {
                let cut = alpha_cut(lod as f32);
                let card = TaperedCard::fit(&[&ReadableRows::of(&fine, 16, cut), &ReadableRows::of(&coarse, 8, cut)]);
                assert_holds_what_reads_as_tree(&card, &[(&fine, 16), (&coarse, 8)], cut);
                for x in card.x.into_iter().chain(card.y.into_iter().take(2)) {
                    assert!((-1.0..=1.0).contains(&x), "{card:?}");
                }
            }
        }
        // The whole square covered: the square.
        let full = level(8, |_, _| 255);
        let card = TaperedCard::fit(&[&ReadableRows::of(&full, 8, 0.5)]);
        assert_eq!(card, TaperedCard { x: [-1.0, 1.0, -1.0, 1.0], y: [-1.0, 1.0, 0.0, 0.0] });
        // Nothing at the cut: no area.
        let faint = level(8, |_, _| 30);
        assert_eq!(TaperedCard::fit(&[&ReadableRows::of(&faint, 8, 0.15)]).area(), 0.0);
    }

    #[test]
    fn the_cut_is_the_shaders() {
        for (lod, cut) in [(0.0, 0.5), (2.0, 0.325), (4.0, 0.15), (9.0, 0.15)] {
            assert!((alpha_cut(lod) - cut).abs() < 1e-6, "level {lod}: {}", alpha_cut(lod));
        }
        let shader = include_str!("../../shaders/reconstruct.inc.wgsl");
        assert!(shader.contains("return mix(0.5, 0.15, clamp(lod / 4.0, 0.0, 1.0));"), "reconstruct.inc.wgsl's alpha_cut is not silhouette::alpha_cut");
        assert!(LOWEST_ALPHA_CUT as f32 / 255.0 <= alpha_cut(9.0));
    }

    #[test]
    fn a_row_reaches_the_cut_where_its_filter_does() {
        // Centres at 0.5, 1.5, 2.5, 3.5: 0, 0.4, 1, 0.2. A cut of 0.2 is met halfway from the
        // first centre to the second (1.0) and at the last centre (3.5; the filter holds its
        // value out to the edge, 4.0); 0.7 between the second and third (2.0) and the third and
        // fourth (2.875).
        let profile = [0.0, 0.4, 1.0, 0.2];
        assert_eq!(reach_along_row(&profile, 0.2), Some((1.0, 4.0)));
        let (l, r) = reach_along_row(&profile, 0.7).unwrap();
        assert!((l - 2.0).abs() < 1e-6 && (r - 2.875).abs() < 1e-6, "{l} {r}");
        assert_eq!(reach_along_row(&profile, 1.5), None);
    }
}
