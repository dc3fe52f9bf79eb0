//! `sylva bench`, `sylva bench compare` and `sylva bench bless`: what each does, and its
//! output files.

use crate::cli::{BenchAction, BenchArgs};
use crate::{open_flight, InputError};
use anyhow::Context;
use std::path::{Path, PathBuf};
use sylva::app::bench::{bench, BenchOptions};
use sylva::bench::compare::{compare, CompareOptions};
use sylva::bench::{default_baseline_path, plot, BenchReport};

/// Runs `args`; returns the exit code (compare's verdict, else 0).
pub fn run(args: BenchArgs) -> anyhow::Result<u8> {
    match args.action {
        Some(BenchAction::Compare { new, base, threshold, max_calibration_cv, max_calibration_shift, out }) => {
            let (new_report, base_report) = (BenchReport::load(&new)?, BenchReport::load(&base)?);
            let dir = out.unwrap_or_else(|| new.parent().map_or_else(|| PathBuf::from("."), Path::to_owned));
            crate::writable_dir(&dir)?;
            let opts = CompareOptions { threshold, max_calibration_cv, max_calibration_shift, ..CompareOptions::default() };
            let cmp = compare(&new_report, &base_report, &opts).map_err(|e| InputError(format!("{} against {}: {e}", new.display(), base.display())))?;
            println!("new {} against base {}", new.display(), base.display());
            println!("{}", cmp.text());
            let write = |name: &str, text: String| {
                let path = dir.join(name);
                std::fs::write(&path, text).with_context(|| path.display().to_string())
            };
            write("compare.json", serde_json::to_string_pretty(&cmp).expect("the comparison serialises"))?;
            write("compare.md", cmp.markdown())?;
            write("compare.svg", plot::svg(&cmp, &new_report, &base_report))?;
            println!("wrote compare.json, compare.md and compare.svg to {}", dir.display());
            Ok(cmp.outcome.exit_code())
        }
        Some(BenchAction::Bless { bench, to }) => {
            let report = BenchReport::load(&bench)?;
            bless(&report, to)?;
            Ok(0)
        }
        None => {
            let scenario = args.scenario.expect("clap requires the scenario without a subcommand");
            if args.warmup >= args.frames {
                return Err(InputError(format!("--warmup {} leaves none of the {} frames to measure", args.warmup, args.frames)).into());
            }
            let out = args.out;
            let (scene, ctx, lightfields, out_dir, _) =
                open_flight(&scenario, args.adapter.as_deref(), args.cache, args.trees, |s| Ok(out.unwrap_or_else(|| Path::new("out").join(&s.name).join("bench"))))?;
            if args.warmup >= scene.frame_count {
                return Err(InputError(format!("--warmup {} leaves none of the flythrough's {} frames to measure", args.warmup, scene.frame_count)).into());
            }
            let opts = BenchOptions {
                out_dir: out_dir.clone(),
                frames: args.frames,
                warmup: args.warmup,
                size: args.size,
                trees: args.trees,
                calibrate_every: args.calibrate_every,
                runs: args.runs,
                progress: true,
            };
            let report = bench(&ctx, &scene, &lightfields, &opts).context("bench failed")?;
            println!("{}", report.summary_text());
            println!("wrote bench.json to {}", out_dir.display());
            if let Some(to) = args.write_baseline {
                bless(&report, to)?;
            }
            Ok(0)
        }
    }
}

/// Writes `report` as the baseline at `to` (or the testbed's default path).
fn bless(report: &BenchReport, to: Option<PathBuf>) -> anyhow::Result<()> {
    let path = to.unwrap_or_else(|| default_baseline_path(&report.testbed));
    report.save(&path)?;
    println!("blessed {} frames of {} as the baseline {}", report.frames.len(), report.scenario, path.display());
    Ok(())
}
