//! `zpm bounds`: the paper's Table 1 for one problem file.

use std::path::PathBuf;

use serde_json::json;

use crate::analysis::bounds::{self, BoundColumn, Bounds, Coverage, Verdict};
use crate::error::ZpmError;
use crate::problem::{KSource, Problem};

/// Arguments of `zpm bounds`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Problem file (JSON).
    problem: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

pub(super) fn run(a: Args) -> Result<i32, ZpmError> {
    let p = Problem::load(&a.problem)?;
    let b = bounds::compute(&p);
    if a.json {
        println!("{}", super::pretty(&bounds_json(&p, &b)));
    } else {
        print!("{}", bounds_text(&p, &b));
    }
    Ok(0)
}

fn verdict_text(v: Verdict) -> &'static str {
    match v {
        Verdict::MeetsCondition => "meets the condition (a path may exist; a solve decides)",
        Verdict::BelowBoundaryTerm => {
            "below the boundary (momentum-conservation) term: no ZPM path under the stated assumptions"
        }
        Verdict::BelowProcessTerm => {
            "below the process (average-rate) term: a path is unlikely (the term is an estimate, eq. 34)"
        }
    }
}

fn bounds_json(p: &Problem, b: &Bounds) -> serde_json::Value {
    let verdict = p.cmg.h0_nms.map(|h0| {
        json!({
            "h0_Nms": h0,
            "no_torque": b.no_torque.verdict(h0),
            "gravity_gradient": b.gravity_gradient.verdict(h0),
            "applies_to": if p.gravity_gradient { "gravity_gradient" } else { "no_torque" },
        })
    });
    let mut v = serde_json::to_value(b).unwrap_or_default();
    if let Some(obj) = v.as_object_mut() {
        obj.insert("problem".into(), json!(p.name));
        obj.insert(
            "covered_by_paper".into(),
            json!(matches!(b.coverage, Coverage::Paper { .. })),
        );
        obj.insert("verdict".into(), verdict.unwrap_or(serde_json::Value::Null));
        obj.insert(
            "momentum_floor".into(),
            serde_json::to_value(bounds::momentum_floor(p)).unwrap_or_default(),
        );
        obj.insert(
            "final_momentum_check".into(),
            bounds::end_momentum_check(p).map_or(serde_json::Value::Null, |c| c.to_json()),
        );
    }
    v
}

fn bounds_text(p: &Problem, b: &Bounds) -> String {
    let m = &p.maneuver;
    let j = &p.inertia_kg_m2;
    let mut s = String::new();
    s += &format!(
        "{}: {:.1}° about [{:.4}, {:.4}, {:.4}] in {} s, n = {} rad/s\n",
        p.name,
        m.angle_rad.to_degrees(),
        m.axis[0],
        m.axis[1],
        m.axis[2],
        m.duration_s,
        p.orbit_rate_rad_s
    );
    if p.principal {
        s += &format!(
            "J = diag({:e}, {:e}, {:e}) kg·m²\n",
            j[(0, 0)],
            j[(1, 1)],
            j[(2, 2)]
        );
    } else {
        s += "J = full tensor (kg·m²)\n";
    }
    let src = |k: KSource| match k {
        KSource::File => "problem file",
        KSource::Geometry => "array geometry",
    };
    s += &format!(
        "CMG: {}, k_min = {:.4} ({}), k for gravity gradient = {:.4}\n",
        p.cmg.kind.as_str(),
        b.k_min,
        src(p.cmg.k_min_source),
        b.k_gravity_gradient
    );
    let (boundary_label, process_label) = match &b.coverage {
        Coverage::Paper { case } => {
            s += &format!("Paper case: {case} (Table 1 applies)\n\n");
            ("boundary term", "process term")
        }
        Coverage::General { reason } => {
            s += &format!(
                "NOT covered by the paper's conditions: {reason}.\n\
                 Shown instead: only what the general inequalities (16), (28), (33) still give.\n\n"
            );
            ("boundary, general (16)/(28)", "process, general (33)")
        }
    };
    s += &format!(
        "{:<28}{:>18}{:>20}\n",
        "per-gyro momentum, N·m·s", "no torque", "gravity gradient"
    );
    let row = |label: &str, a: f64, b: f64| format!("{label:<28}{a:>18.2}{b:>20.2}\n");
    let (nt, gg): (&BoundColumn, &BoundColumn) = (&b.no_torque, &b.gravity_gradient);
    s += &row(boundary_label, nt.boundary_term_nms, gg.boundary_term_nms);
    s += &row(process_label, nt.process_term_nms, gg.process_term_nms);
    s += &row("h0_min", nt.h0_min_nms, gg.h0_min_nms);
    s += &format!(
        "{:<28}{:>18}{:>20}\n",
        "governs",
        format!("{:?}", nt.governs).to_lowercase(),
        format!("{:?}", gg.governs).to_lowercase()
    );
    s += &format!(
        "\nmomentum change between the holds: {:.2} N·m·s (array total)\n\
         gravity-gradient accumulation bound: {:.2} N·m·s, {}\n",
        b.boundary_momentum_nms,
        b.gravity_gradient_accumulation_nms,
        b.gravity_gradient_accumulation_formula
    );
    let f = bounds::momentum_floor(p);
    s += &format!(
        "momentum floor of any path (this problem's end states and environment): {:.2} N·m·s \
         (array total), set by {}; conservation between the end states {:.2} N·m·s, the \
         environment's largest impulse {:.2} N·m·s\n",
        f.floor_nms,
        f.binding.reason(),
        f.conservation_nms,
        f.impulse_nms
    );
    if let Some(c) = bounds::end_momentum_check(p) {
        let v = |x: [f64; 3]| format!("[{:.3}, {:.3}, {:.3}]", x[0], x[1], x[2]);
        s += &format!(
            "fixed final CMG momentum {} N·m·s; conservation without environment torque demands \
             {} N·m·s (body), {:.3} N·m·s apart, against the environment's largest impulse {:.2} \
             N·m·s{}\n",
            v(c.fixed_nms),
            v(c.conserved_nms),
            c.gap_nms,
            c.impulse_nms,
            if c.contradicts() {
                ": no path exists"
            } else {
                ""
            }
        );
    }
    if let Some(h0) = p.cmg.h0_nms {
        s += &format!("\nHardware h0 = {h0} N·m·s:\n");
        s += &format!("  no torque:        {}\n", verdict_text(nt.verdict(h0)));
        s += &format!("  gravity gradient: {}\n", verdict_text(gg.verdict(h0)));
        s += &format!(
            "  (this problem's environment: {})\n",
            if p.gravity_gradient {
                "gravity gradient"
            } else {
                "no torque"
            }
        );
    }
    if let Some((limit, floor)) = crate::pipeline::limit::below_floor(p) {
        s += &format!(
            "\nThe momentum limit {limit:.2} N·m·s is below the momentum floor {floor:.2} N·m·s: \
             no path exists within it.\n"
        );
    }
    s
}
