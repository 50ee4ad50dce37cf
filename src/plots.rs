//! Figures in the layout of the paper's Fig. 4/5: (a) yaw, pitch, roll;
//! (b) CMG momentum components; (c) `|h|` with the peak and the analytic
//! bound. PNG and SVG, drawn with plotters and the DejaVu Sans font shipped
//! in `assets/fonts` (no system libraries).

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::error::ZpmError;
use crate::output::write_atomic;
use crate::trajectory::Report;

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // A shipped font cannot fail to parse; if it did, text would be blank.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Size of a figure (px).
pub const SIZE: (u32, u32) = (1000, 1250);

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    r: &Report,
    title: &str,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 26)).map_err(err)?;
    let panels = root.split_evenly((3, 1));
    let d = &r.dense;
    let t_end = *d.t_s.last().unwrap_or(&1.0);
    let colors = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
    ];

    let draw_series = |area: &DrawingArea<DB, Shift>,
                       caption: &str,
                       y_label: &str,
                       series: &[(&str, Vec<f64>)],
                       lines: &[(String, f64, RGBColor)],
                       legend_at: SeriesLabelPosition|
     -> Result<(), String> {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for (_, s) in series {
            for v in s {
                lo = lo.min(*v);
                hi = hi.max(*v);
            }
        }
        for (_, v, _) in lines {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        let pad = ((hi - lo) * 0.08).max(1e-9);
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 20))
            .margin(12)
            .margin_right(30)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_desc(y_label)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .draw()
            .map_err(err)?;
        for (i, (name, s)) in series.iter().enumerate() {
            let c = colors[i % colors.len()];
            chart
                .draw_series(LineSeries::new(
                    d.t_s.iter().copied().zip(s.iter().copied()),
                    c.stroke_width(2),
                ))
                .map_err(err)?
                .label(*name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        for (name, v, c) in lines {
            let c = *c;
            chart
                .draw_series(DashedLineSeries::new(
                    [(0.0, *v), (t_end, *v)],
                    8,
                    5,
                    c.stroke_width(2),
                ))
                .map_err(err)?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(legend_at)
            .draw()
            .map_err(err)?;
        Ok(())
    };

    let col = |k: usize, f: &dyn Fn(&[f64; 3]) -> f64| -> Vec<f64> {
        match k {
            0 => d.euler_deg.iter().map(f).collect(),
            _ => d.h_nms.iter().map(f).collect(),
        }
    };
    draw_series(
        &panels[0],
        "(a) attitude, 3-2-1 Euler angles",
        "angle (deg)",
        &[
            ("yaw ψ", col(0, &|v| v[0])),
            ("pitch θ", col(0, &|v| v[1])),
            ("roll φ", col(0, &|v| v[2])),
        ],
        &[],
        SeriesLabelPosition::UpperLeft,
    )?;
    draw_series(
        &panels[1],
        "(b) CMG momentum, body components",
        "h (N·m·s)",
        &[
            ("hx", col(1, &|v| v[0])),
            ("hy", col(1, &|v| v[1])),
            ("hz", col(1, &|v| v[2])),
        ],
        &[],
        SeriesLabelPosition::UpperLeft,
    )?;
    let peak = r.peak_dense_nms();
    let bound = r.problem.cmg.k_min * r.bound_nms();
    draw_series(
        &panels[2],
        "(c) CMG momentum magnitude",
        "|h| (N·m·s)",
        &[("|h|", d.h_norm_nms.clone())],
        &[
            (format!("peak {peak:.1} N·m·s"), peak, RGBColor(214, 39, 40)),
            (
                format!("k_min·h0 bound {bound:.1} N·m·s"),
                bound,
                RGBColor(100, 100, 100),
            ),
        ],
        SeriesLabelPosition::LowerRight,
    )?;
    root.present().map_err(err)?;
    Ok(())
}

/// Write `stem.png` and `stem.svg` for a report; returns their paths.
pub fn figure(r: &Report, dir: &Path, stem: &str, title: &str) -> Result<Vec<PathBuf>, ZpmError> {
    register_font();
    let wrap = |path: &Path, e: String| ZpmError::Write {
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    };
    std::fs::create_dir_all(dir).map_err(|e| ZpmError::Write {
        path: dir.to_path_buf(),
        source: e,
    })?;
    let svg_path = dir.join(format!("{stem}.svg"));
    let mut svg = String::new();
    draw(
        SVGBackend::with_string(&mut svg, SIZE).into_drawing_area(),
        r,
        title,
    )
    .map_err(|e| wrap(&svg_path, e))?;
    write_atomic(&svg_path, svg.as_bytes())?;
    let png_path = dir.join(format!("{stem}.png"));
    let partial = dir.join(format!("{stem}.partial.png"));
    draw(
        BitMapBackend::new(&partial, SIZE).into_drawing_area(),
        r,
        title,
    )
    .map_err(|e| wrap(&png_path, e))?;
    std::fs::rename(&partial, &png_path).map_err(|e| ZpmError::Write {
        path: png_path.clone(),
        source: e,
    })?;
    Ok(vec![png_path, svg_path])
}
