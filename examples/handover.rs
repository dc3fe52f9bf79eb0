//! The hand-over from impostors to the terrain's canopy layer (`sylva::report::handover`):
//! `dense.ron`'s fir alone on flat ground, a camera 1,000 m up pitched 30° down, haze off, the
//! sun behind the camera (front-lit) and ahead of it (back-lit). Per 100 m of distance from
//! the eye, from 0.3 R to 3 R, it prints the mean linear luminance of the scene and of the
//! canopy-only picture, their ratio, and the scene's tree share and tree and floor luminance.
//!
//! ```text
//! cargo run --release --example handover -- 640x360 300 3000 [--sun 20] [--slope 20] [--no-billboards] [--acceptance]
//! ```
//!
//! `--acceptance` prints issue 11's figures instead of the table (`sylva::report::profile`):
//! the radial profile in 25 m rings from 0.5 R to 3 R against a smooth fit through the rings
//! outside the band, the step across the band with the fit removed, and range invariance, the
//! view with impostors to R / 2.5 and to R compared in 32 × 32 blocks between those ranges.
//!
//! (size, trees per hectare, R in metres; `--slope` tilts the ground by so many degrees, rising
//! ahead of the camera, or falling away where negative; `--no-billboards` draws every tree in the main mode.
//! The camera's nearest ground lies 1.19 km away, so an R of 3 km shows impostors before the
//! band.)

use sylva::lightfield::LightFieldBake;
use sylva::report::{handover, profile};
use sylva::sun::SunPosition;
use sylva::Scene;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let positional: Vec<&String> = args.iter().take_while(|a| !a.starts_with("--")).collect();
    let size = positional.first().map_or("640x360", |s| s.as_str());
    let density_per_ha: f64 = positional.get(1).map_or(Ok(300.0), |d| d.parse())?;
    let reach_m: f64 = positional.get(2).map_or(Ok(3_000.0), |d| d.parse())?;
    let flag = |name: &str, default: f64| args.iter().position(|a| a == name).and_then(|k| args.get(k + 1)).map_or(Ok(default), |e| e.parse::<f64>());
    let elevation_deg = flag("--sun", 45.0)?;
    let slope_deg = flag("--slope", 0.0)?;
    let (w, h) = size.split_once('x').ok_or_else(|| anyhow::anyhow!("size {size}: expected WxH"))?;
    let size = sylva::scenario::check_image_size(w.parse()?, h.parse()?).map_err(anyhow::Error::msg)?;
    let ctx = sylva::gpu::create_headless(None)?;
    let dense = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/dense.ron");
    let mut stand = handover::sloped_stand(&Scene::build(&sylva::scenario::load_file(&dense)?)?, density_per_ha, reach_m, slope_deg);
    if args.iter().any(|a| a == "--no-billboards") {
        stand.render.impostor.far_mode = stand.render.trees;
    }
    let cache = sylva::app::bake::default_cache_dir();
    let lightfields: Vec<Option<LightFieldBake>> = sylva::app::bake::cook_scene(&ctx, &stand, Some(&cache))?.into_iter().map(|c| c.map(|c| c.bake)).collect();
    println!("{density_per_ha} trees/ha, impostors to R = {reach_m:.0} m (the band from {:.0} m), the sun {elevation_deg}° high, ground sloped {slope_deg}°, {}x{}", 0.8 * reach_m, size.0, size.1);
    for (name, azimuth_deg) in [("front-lit (sun behind)", 180.0), ("back-lit (sun ahead)", 0.0)] {
        let sun = SunPosition { azimuth_deg, elevation_deg };
        if args.iter().any(|a| a == "--acceptance") {
            print_acceptance(&ctx, &stand, &lightfields, name, sun, size, reach_m);
            continue;
        }
        let rings = handover::measure(&ctx, &stand, &lightfields, sun, size, 100.0, 3.0 * reach_m);
        println!("\n{name}\n  ring m   pixels   scene   canopy   scene/canopy   tree share   tree L   floor L");
        for r in rings.iter().filter(|r| r.from_m >= 0.3 * reach_m) {
            println!(
                "  {:>6.0}  {:>7}  {:>6.4}  {:>7.4}  {:>13.3}  {:>11.3}  {:>7.4}  {:>8.4}",
                r.from_m, r.pixels, r.scene, r.canopy, r.scene / r.canopy, r.tree_share, r.tree, r.floor
            );
        }
    }
    Ok(())
}

/// Issue 11's acceptance figures for one lighting.
fn print_acceptance(ctx: &sylva::gpu::GpuContext, stand: &Scene, lightfields: &[Option<LightFieldBake>], name: &str, sun: SunPosition, size: (u32, u32), reach_m: f64) {
    let rings = handover::measure(ctx, stand, lightfields, sun, size, 25.0, 3.0 * reach_m);
    let check = profile::radial_profile(&rings, reach_m, handover::exposure(stand), 20);
    println!("\n{name}: radial profile, 25 m rings from {:.0} to {:.0} m, fit rms {:.2} % outside the band", 0.5 * reach_m, 3.0 * reach_m, 100.0 * check.fit_rms);
    println!("  band ring m   ring/fit   dE2000");
    for b in &check.band {
        println!("  {:>11.0}  {:>9.4}  {:>7.3}", b.from_m, b.luminance_ratio, b.delta_e);
    }
    let worst = check.band.iter().map(|b| (b.luminance_ratio - 1.0).abs()).fold(0.0, f64::max);
    let worst_de = check.band.iter().map(|b| b.delta_e).fold(0.0, f64::max);
    println!("  band: luminance within {:.2} % of the fit, dE2000 at most {worst_de:.3}; step across the band, fit removed: {:+.2} %", 100.0 * worst, 100.0 * check.step);
    let near_reach = reach_m / 2.5;
    let blocks = handover::range_invariance(ctx, stand, lightfields, sun, size, near_reach, reach_m);
    let within = blocks.iter().filter(|b| b.delta_e <= 1.0).count();
    let mean = blocks.iter().map(|b| b.delta_e).sum::<f64>() / blocks.len().max(1) as f64;
    let max = blocks.iter().map(|b| b.delta_e).fold(0.0, f64::max);
    let means_within = blocks.iter().filter(|b| b.delta_e_of_means <= 1.0).count();
    let means_max = blocks.iter().map(|b| b.delta_e_of_means).fold(0.0, f64::max);
    println!("  blocks' mean colours: {means_within} of {} with dE2000 <= 1, max {means_max:.3}", blocks.len());
    let ratios = blocks.iter().map(|b| b.luminance_ratio);
    let (lo, hi) = ratios.fold((f64::MAX, 0.0f64), |(lo, hi), r| (lo.min(r), hi.max(r)));
    println!(
        "  range invariance, impostors to {near_reach:.0} m against {reach_m:.0} m: {within} of {} blocks with mean dE2000 <= 1 ({:.0} %), mean {mean:.3}, max {max:.3}; luminance far/near {lo:.3}..{hi:.3}",
        blocks.len(),
        100.0 * within as f64 / blocks.len().max(1) as f64
    );
}
