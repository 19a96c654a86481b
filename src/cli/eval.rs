//! `moment-servo eval`: test a tilt network at views it was not trained on.

use super::source::{Imaging, SUPERSAMPLE, make_source};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use moment_servo_core::estimator::{NnTilt, TiltEstimator};
use moment_servo_core::target::Target;
use moment_servo_workbench::eval::{ErrorStats, Placement, evaluate, half_step_axis, points_csv};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The network: a file written by `moment-servo train`, or a shipped
    /// network by name (star, whale, star_paper, whale_paper).
    net: PathBuf,
    /// Target to view; default the one the network was trained on (the
    /// outline its file carries, or its grid's target by name).
    #[arg(long)]
    target: Option<String>,
    /// Where the moments come from.
    #[arg(long, value_parser = super::choice::<Imaging>(), default_value = "exact")]
    renderer: Imaging,
    /// Output directory: TARGET_NET_eval.csv, the heat maps TARGET_NET_dbeta.png
    /// and TARGET_NET_dgamma.png, and with --off-manifold TARGET_NET_off_manifold.csv.
    #[arg(long, alias = "out-dir", value_name = "DIR", default_value = "out/eval")]
    out: PathBuf,
    /// Also sweep views off the training manifold: the target's centre at up
    /// to +-150 px from the principal point and depths 0.1..0.6 m.
    #[arg(long)]
    off_manifold: bool,
}

pub fn run(args: Args) -> Result<()> {
    let moment_servo_workbench::resolve::Net { shown, file: net } = moment_servo_workbench::resolve::open_net(&args.net)?;
    let prov = net.provenance.clone();
    let nn = NnTilt::new(net).with_context(|| format!("{shown}: the estimator needs its grid target"))?;
    let target = match &args.target {
        Some(name) => Target::by_name(name)?,
        None => nn.target().clone(),
    };
    if target.name != prov.grid.target {
        eprintln!("warning: {shown} was trained on `{}`, evaluating on `{}`", prov.grid.target, target.name);
    }
    let (source, images) = make_source(args.renderer, prov.grid.camera, SUPERSAMPLE)?;
    eprintln!("images: {images}");
    let est: &dyn TiltEstimator = &nn;
    super::args::out_dir(&args.out, "--out")?;
    let axis = half_step_axis(prov.grid.range_deg, prov.grid.step_deg);
    let n = axis.len();
    let bar =
        ProgressBar::new((n * n) as u64).with_style(ProgressStyle::with_template("eval {bar:40} {pos}/{len} views").expect("template"));
    let at = Placement { x_px: 0.0, y_px: 0.0, depth_m: prov.grid.depth_m };
    let points = evaluate(est, &target, source.as_ref(), &axis, at, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let s = ErrorStats::of(&points);
    let stem = format!("{}_{}", target.name, args.net.file_stem().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default());
    println!(
        "{} on {}: {} views at the half-step grid (+-{} deg), Z = {} m, centred",
        est.name(),
        target.name,
        s.n,
        axis[n - 1],
        at.depth_m
    );
    println!("  max |d beta| = {:.4} deg, max |d gamma| = {:.4} deg", s.max_beta_deg, s.max_gamma_deg);
    println!("  RMS  d beta  = {:.4} deg, RMS  d gamma  = {:.4} deg", s.rms_beta_deg, s.rms_gamma_deg);
    let csv = args.out.join(format!("{stem}_eval.csv"));
    std::fs::write(&csv, points_csv(&points)).with_context(|| format!("cannot write {}", csv.display()))?;
    let scale = s.max_beta_deg.max(s.max_gamma_deg);
    for (name, f) in [("beta", 0), ("gamma", 1)] {
        let v: Vec<f64> = points.iter().map(|p| if f == 0 { p.d_beta_deg() } else { p.d_gamma_deg() }).collect();
        let png = args.out.join(format!("{stem}_d{name}.png"));
        let fig = crate::report::plots::Heatmap {
            title: format!("{name} error of {shown} on {}, Z = {} m, centred", target.name, at.depth_m),
            values: v,
            axis: axis.clone(),
            x_desc: "gamma (deg)".into(),
            y_desc: "beta (deg)".into(),
            scale,
            bar_desc: format!("{name}_hat - {name} (deg)"),
        };
        crate::report::plots::save(&png, &fig).map_err(|e| anyhow::anyhow!("writing {}: {e}", png.display()))?;
    }
    println!(
        "  wrote {} and {stem}_dbeta.png, {stem}_dgamma.png (beta up, gamma across, +-{last:.1} deg; blue -{scale:.3} .. white 0 .. red +{scale:.3} deg)",
        csv.display(),
        last = axis[n - 1]
    );
    if args.off_manifold {
        let csv = args.out.join(format!("{stem}_off_manifold.csv"));
        off_manifold(est, &target, source.as_ref(), prov.grid.range_deg, &csv)?;
        println!("  wrote {}", csv.display());
    }
    Ok(())
}

/// Max and RMS errors on a 5-degree tilt grid for each placement.
fn off_manifold(
    est: &dyn TiltEstimator,
    target: &Target,
    source: &dyn moment_servo_core::source::MomentSource,
    range: f64,
    csv: &std::path::Path,
) -> Result<()> {
    let mut all = String::from("x_px,y_px,depth_m,beta_deg,gamma_deg,beta_hat_deg,gamma_hat_deg,clipped\n");
    let r = (range / 5.0).floor() * 5.0 - 5.0;
    let axis: Vec<f64> = (0..).map(|k| -r + 5.0 * k as f64).take_while(|b| *b <= r + 1e-9).collect();
    println!("off the training manifold ({}x{} tilts, +-{r} deg, step 5):", axis.len(), axis.len());
    println!("  x_px   y_px  depth_m   max|db|  max|dg|   rms db   rms dg   (deg; over views inside the image)  clipped");
    for &(x, y) in &[(0.0, 0.0), (75.0, 0.0), (150.0, 0.0), (0.0, 150.0), (-150.0, -150.0), (150.0, 150.0)] {
        for &z in &[0.1, 0.2, 0.3, 0.45, 0.6] {
            let at = Placement { x_px: x, y_px: y, depth_m: z };
            match evaluate(est, target, source, &axis, at, &|| {}) {
                Ok(p) => {
                    for q in &p {
                        all.push_str(&format!(
                            "{x:?},{y:?},{z:?},{:?},{:?},{:?},{:?},{}\n",
                            q.beta_deg, q.gamma_deg, q.beta_hat_deg, q.gamma_hat_deg, q.clipped as u8
                        ));
                    }
                    let inside: Vec<_> = p.iter().copied().filter(|q| !q.clipped).collect();
                    let s = ErrorStats::of(&inside);
                    println!(
                        "  {x:5.0}  {y:5.0}  {z:6.2}   {:7.3}  {:7.3}  {:7.3}  {:7.3}   {}",
                        s.max_beta_deg,
                        s.max_gamma_deg,
                        s.rms_beta_deg,
                        s.rms_gamma_deg,
                        p.len() - inside.len()
                    );
                }
                Err(e) => println!("  {x:5.0}  {y:5.0}  {z:6.2}   failed: {e}"),
            }
        }
    }
    std::fs::write(csv, all).with_context(|| format!("cannot write {}", csv.display()))?;
    Ok(())
}
