//! A finished sweep's `summary.md` and figures: the share of cases with a
//! verified path and the failures with their causes; every case's row;
//! heat maps of the verified peak over two swept axes with the analytic
//! bound's contour; the peak against the angle.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use crate::error::ZpmError;
use crate::report::output::write_atomic;
use crate::report::plots::register_font;
use crate::sweep::record::CaseRecord;
use crate::sweep::spec::{MapAxes, SweepSpec};

/// Most maps drawn (one per combination of the axes not on the map).
const MAX_MAPS: usize = 8;
/// Most series on the peak-against-angle figure.
const MAX_SERIES: usize = 10;

/// Write `summary.md` and the figures into `dir`; returns the files.
///
/// # Errors
/// A [`ZpmError::Write`].
pub fn write(
    spec: &SweepSpec,
    records: &BTreeMap<usize, CaseRecord>,
    dir: &Path,
) -> Result<Vec<PathBuf>, ZpmError> {
    let mut figures = Vec::new();
    if spec.search.is_none()
        && let Some(m) = &spec.map
    {
        figures.extend(maps(spec, m, records, dir)?);
    }
    if spec.search.is_none() && spec.axes.iter().any(|a| a.key == "maneuver.angle_deg") {
        figures.extend(peak_against_angle(spec, records, dir)?);
    }
    let md = markdown(spec, records, &figures, dir);
    let path = dir.join("summary.md");
    write_atomic(&path, md.as_bytes())?;
    figures.push(path);
    Ok(figures)
}

/// A value as a table cell.
fn cell(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Number(n) => n.as_f64().map_or_else(|| n.to_string(), |x| format!("{x}")),
        other => other.to_string(),
    }
}

fn num(x: Option<f64>, digits: usize) -> String {
    x.map_or_else(|| "–".into(), |v| format!("{v:.digits$}"))
}

/// The summary's text.
fn markdown(
    spec: &SweepSpec,
    records: &BTreeMap<usize, CaseRecord>,
    figures: &[PathBuf],
    dir: &Path,
) -> String {
    let total = records.len();
    let ok = records.values().filter(|r| r.converged()).count();
    let uncertified = records
        .values()
        .filter(|r| r.verified && !r.converged())
        .count();
    let share = if total > 0 {
        100.0 * ok as f64 / total as f64
    } else {
        0.0
    };
    let mut s = format!("# Sweep `{}`\n\n", spec.name);
    if let Some(d) = &spec.description {
        s += &format!("{d}\n\n");
    }
    let axes: Vec<String> = spec
        .axes
        .iter()
        .map(|a| format!("`{}` ({} values)", a.key, a.values.len()))
        .collect();
    s += &format!(
        "{total} cases ({:?} over {}). Converged and verified: **{ok} of {total} ({share:.1} %)**; a path verified by propagation without a converged SQP (feasible, optimality not certified): {uncertified}.\n\n",
        spec.combine,
        axes.join(", ")
    );
    if let Some(search) = &spec.search {
        s += &format!(
            "Each case searches `{}` in [{}, {}] to {} by bisection: a probe has a path when its solve converges and propagation verifies it.\n\n",
            search.key(),
            search.from,
            search.to,
            search.tolerance
        );
    }
    let failures: Vec<&CaseRecord> = records.values().filter(|r| !r.converged()).collect();
    if !failures.is_empty() {
        s += "## Cases not converged and verified\n\n| case | values | status | cause |\n|---:|---|---|---|\n";
        for r in &failures {
            let cause = r.error.clone().unwrap_or_else(|| cause_of(r));
            s += &format!(
                "| {} | {} | {} | {} |\n",
                r.case,
                r.values,
                r.status.as_str(),
                cause
            );
        }
        s += "\n";
    }
    for f in figures {
        if let Ok(rel) = f.strip_prefix(dir)
            && f.extension().is_some_and(|e| e == "png")
        {
            s += &format!("![{}]({})\n\n", rel.display(), rel.display());
        }
    }
    s += &super::duration::section(records, &super::duration::beaten(spec, records));
    s += &case_table(spec, records);
    s
}

/// A failure's cause in words, from its status.
fn cause_of(r: &CaseRecord) -> String {
    match r.status.as_str() {
        "subproblem-infeasible" => "no path: a subproblem was proven infeasible".into(),
        "peak-above-limit" => {
            "no path: the minimum peak without the limit (verified) exceeds it".into()
        }
        "drive-above-limit" => {
            "no path: the least scale of the torque and momentum-rate limits at which the turn \
             has a path (verified) is above 1"
                .into()
        }
        "below-momentum-floor" => {
            "no path: the limit is below the momentum floor (a proof; docs/model.md §6)".into()
        }
        "final-momentum-unreachable" => {
            "no path: conservation of angular momentum contradicts the fixed final momentum (a \
             proof; docs/model.md §6)"
                .into()
        }
        "not-verified" => {
            "converged, but propagation misses the target or the peak does not hold between the \
             nodes on every mesh"
                .into()
        }
        "time-limit" => "the time budget ran out".into(),
        other => format!("the solve ended {other}"),
    }
}

/// Every case's row.
fn case_table(spec: &SweepSpec, records: &BTreeMap<usize, CaseRecord>) -> String {
    let keys: Vec<&str> = spec.axes.iter().map(|a| a.key.as_str()).collect();
    let search = spec.search.is_some();
    let mut s = String::from("## Cases\n\n| case | ");
    s += &keys.join(" | ");
    if search {
        s += " | outcome | path at | none found at | probes | peak (N·m·s) |\n|---:|";
        s += &"---|".repeat(keys.len());
        s += "---|---:|---:|---:|---:|\n";
    } else {
        s += " | status | peak (N·m·s) | per gyro (N·m·s) | bound (N·m·s) | ratio | verdict | iterations |\n|---:|";
        s += &"---|".repeat(keys.len());
        s += "---|---:|---:|---:|---:|---|---:|\n";
    }
    for r in records.values() {
        let vals: Vec<String> = keys
            .iter()
            .map(|k| r.values.get(*k).map_or("–".into(), cell))
            .collect();
        s += &format!("| {} | {} | ", r.case, vals.join(" | "));
        match (&r.search, search) {
            (Some(q), true) => {
                s += &format!(
                    "{} | {} | {} | {} | {} |\n",
                    serde_json::to_value(q.outcome).map_or("–".into(), |v| cell(&v)),
                    num(q.feasible_at, 1),
                    num(q.infeasible_at, 1),
                    q.probes.len(),
                    num(r.peak_nms, 2)
                );
            }
            _ => {
                s += &format!(
                    "{} | {} | {} | {} | {} | {} | {} |\n",
                    r.status.as_str(),
                    num(r.peak_nms, 2),
                    num(r.per_gyro_peak_nms, 2),
                    num(r.bound_nms, 2),
                    num(r.ratio, 4),
                    r.verdict
                        .and_then(|v| serde_json::to_value(v).ok())
                        .map_or("–".into(), |v| cell(&v)),
                    r.iterations.map_or("–".into(), |i| i.to_string())
                );
            }
        }
    }
    s
}

/// The numeric value of `key` in a record.
fn value_of(r: &CaseRecord, key: &str) -> Option<f64> {
    r.values.get(key).and_then(Value::as_f64)
}

/// The other axes' values of a record, as a label (`k=v, …`).
fn others(spec: &SweepSpec, r: &CaseRecord, skip: &[&str]) -> String {
    spec.axes
        .iter()
        .filter(|a| !skip.contains(&a.key.as_str()))
        .map(|a| {
            format!(
                "{}={}",
                a.key,
                r.values.get(&a.key).map_or("–".into(), cell)
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// One cell of a map.
struct MapCell {
    /// Colour value: verified peak over capacity (or over the bound).
    value: Option<f64>,
    /// Contour field: zero where the analytic bound meets the capacity.
    field: Option<f64>,
}

/// The heat maps of `m`'s axes, one per combination of the other axes.
fn maps(
    spec: &SweepSpec,
    m: &MapAxes,
    records: &BTreeMap<usize, CaseRecord>,
    dir: &Path,
) -> Result<Vec<PathBuf>, ZpmError> {
    let axis_values = |key: &str| -> Vec<f64> {
        spec.axes
            .iter()
            .find(|a| a.key == key)
            .map(|a| a.values.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default()
    };
    let (xs, ys) = (axis_values(&m.x), axis_values(&m.y));
    let mut groups: BTreeMap<String, Vec<&CaseRecord>> = BTreeMap::new();
    for r in records.values() {
        groups
            .entry(others(spec, r, &[&m.x, &m.y]))
            .or_default()
            .push(r);
    }
    let mut files = Vec::new();
    for (k, (label, rs)) in groups.iter().take(MAX_MAPS).enumerate() {
        let grid = map_grid(m, &xs, &ys, rs);
        let stem = if groups.len() == 1 {
            "map".to_string()
        } else {
            format!("map-{k}")
        };
        let by_capacity = rs.iter().any(|r| r.capacity_nms.is_some()) || m.h0_nms.is_some();
        let title = format!(
            "{}{}{}",
            spec.name,
            if label.is_empty() { "" } else { ": " },
            label
        );
        let legend = if by_capacity {
            "verified peak / array capacity k_min·h0; line: analytic bound = h0"
        } else {
            "verified per-gyro peak / analytic bound; line: ratio 1"
        };
        let fig = MapFigure {
            title: &title,
            legend,
            keys: (&m.x, &m.y),
            values: (&xs, &ys),
            grid: &grid,
        };
        files.extend(draw_files(dir, &stem, (1000, 760), &fig)?);
    }
    Ok(files)
}

/// The cells of one map (`grid[j][i]` at `(xs[i], ys[j])`).
fn map_grid(m: &MapAxes, xs: &[f64], ys: &[f64], rs: &[&CaseRecord]) -> Vec<Vec<MapCell>> {
    let mut grid: Vec<Vec<MapCell>> = ys
        .iter()
        .map(|_| {
            xs.iter()
                .map(|_| MapCell {
                    value: None,
                    field: None,
                })
                .collect()
        })
        .collect();
    for r in rs {
        let (Some(x), Some(y)) = (value_of(r, &m.x), value_of(r, &m.y)) else {
            continue;
        };
        let (Some(i), Some(j)) = (
            xs.iter().position(|&v| v == x),
            ys.iter().position(|&v| v == y),
        ) else {
            continue;
        };
        let capacity = m
            .h0_nms
            .and_then(|h0| r.k_min.map(|k| k * h0))
            .or(r.capacity_nms);
        let c = &mut grid[j][i];
        match capacity {
            Some(cap) => {
                c.value = r
                    .converged()
                    .then_some(r.peak_nms)
                    .flatten()
                    .map(|p| p / cap);
                c.field = r.bound_nms.zip(r.k_min).map(|(b, k)| b * k / cap - 1.0);
            }
            None => {
                c.value = r.converged().then_some(r.ratio).flatten();
                c.field = c.value.map(|v| v - 1.0);
            }
        }
    }
    grid
}

/// Colour of a map value: green below 0.8, yellow at 1, red from 1.2.
fn color(v: f64) -> RGBColor {
    let t = ((v - 0.8) / 0.4).clamp(0.0, 1.0);
    let (g, y, r) = (
        (26.0, 150.0, 65.0),
        (255.0, 230.0, 80.0),
        (215.0, 48.0, 39.0),
    );
    let mix = |a: (f64, f64, f64), b: (f64, f64, f64), s: f64| {
        RGBColor(
            (a.0 + (b.0 - a.0) * s) as u8,
            (a.1 + (b.1 - a.1) * s) as u8,
            (a.2 + (b.2 - a.2) * s) as u8,
        )
    };
    if t < 0.5 {
        mix(g, y, 2.0 * t)
    } else {
        mix(y, r, 2.0 * t - 1.0)
    }
}

/// The zero line of the cell-centre field by marching squares, in cell
/// coordinates (`(i + 0.5, j + 0.5)` at cell `(i, j)`).
fn contour(grid: &[Vec<MapCell>]) -> Vec<[(f64, f64); 2]> {
    let mut segments = Vec::new();
    let f = |i: usize, j: usize| grid.get(j).and_then(|row| row.get(i)).and_then(|c| c.field);
    let ny = grid.len();
    let nx = grid.first().map_or(0, Vec::len);
    for j in 0..ny.saturating_sub(1) {
        for i in 0..nx.saturating_sub(1) {
            let corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
            let vals: Option<Vec<f64>> = corners.iter().map(|&(a, b)| f(a, b)).collect();
            let Some(vals) = vals else { continue };
            let mut points = Vec::new();
            for e in 0..4 {
                let (a, b) = (e, (e + 1) % 4);
                let (va, vb) = (vals[a], vals[b]);
                if (va < 0.0) != (vb < 0.0) {
                    let s = va / (va - vb);
                    let (pa, pb) = (corners[a], corners[b]);
                    let x = pa.0 as f64 + s * (pb.0 as f64 - pa.0 as f64) + 0.5;
                    let y = pa.1 as f64 + s * (pb.1 as f64 - pa.1 as f64) + 0.5;
                    points.push((x, y));
                }
            }
            for pair in points.chunks(2) {
                if let [p, q] = pair {
                    segments.push([*p, *q]);
                }
            }
        }
    }
    segments
}

/// One heat map.
struct MapFigure<'a> {
    title: &'a str,
    legend: &'a str,
    keys: (&'a str, &'a str),
    values: (&'a [f64], &'a [f64]),
    grid: &'a [Vec<MapCell>],
}

impl Figure for MapFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> Result<(), String> {
        let (title, legend, (xk, yk), (xs, ys), grid) =
            (self.title, self.legend, self.keys, self.values, self.grid);
        draw_map(area, (title, legend), (xk, yk), (xs, ys), grid)
    }
}

fn draw_map<DB: DrawingBackend>(
    area: DrawingArea<DB, Shift>,
    (title, legend): (&str, &str),
    (xk, yk): (&str, &str),
    (xs, ys): (&[f64], &[f64]),
    grid: &[Vec<MapCell>],
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    area.fill(&WHITE).map_err(err)?;
    let area = area.titled(title, ("sans-serif", 22)).map_err(err)?;
    let (nx, ny) = (xs.len() as f64, ys.len() as f64);
    let mut chart = ChartBuilder::on(&area)
        .caption(legend, ("sans-serif", 16))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..nx, 0.0..ny)
        .map_err(err)?;
    let label = |vals: &[f64], v: f64| {
        let k = v.floor() as usize;
        if (v - k as f64 - 0.5).abs() < 1e-6 && k < vals.len() {
            format!("{}", vals[k])
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(2 * xs.len() + 1)
        .y_labels(2 * ys.len() + 1)
        .x_label_formatter(&|v| label(xs, *v))
        .y_label_formatter(&|v| label(ys, *v))
        .x_desc(xk)
        .y_desc(yk)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(err)?;
    for (j, row) in grid.iter().enumerate() {
        for (i, c) in row.iter().enumerate() {
            let (x0, y0) = (i as f64, j as f64);
            let fill = c.value.map_or(RGBColor(200, 200, 200), color);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0, y0), (x0 + 1.0, y0 + 1.0)],
                    fill.filled(),
                )))
                .map_err(err)?;
            let text = c.value.map_or("no path".to_string(), |v| format!("{v:.2}"));
            chart
                .draw_series(std::iter::once(Text::new(
                    text,
                    (x0 + 0.3, y0 + 0.55),
                    ("sans-serif", 14).into_font().color(&BLACK),
                )))
                .map_err(err)?;
        }
    }
    for seg in contour(grid) {
        chart
            .draw_series(std::iter::once(PathElement::new(
                seg.to_vec(),
                BLACK.stroke_width(3),
            )))
            .map_err(err)?;
    }
    area.present().map_err(err)?;
    Ok(())
}

/// Verified peak against `maneuver.angle_deg`, one series per combination
/// of the other axes.
fn peak_against_angle(
    spec: &SweepSpec,
    records: &BTreeMap<usize, CaseRecord>,
    dir: &Path,
) -> Result<Vec<PathBuf>, ZpmError> {
    let key = "maneuver.angle_deg";
    let mut series: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    for r in records.values() {
        if let (true, Some(a), Some(p)) = (r.converged(), value_of(r, key), r.peak_nms) {
            series
                .entry(others(spec, r, &[key]))
                .or_default()
                .push((a, p));
        }
    }
    if series.is_empty() {
        return Ok(Vec::new());
    }
    for pts in series.values_mut() {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    let all = series.values().flatten();
    let (mut lo, mut hi, mut top) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for &(a, p) in all {
        lo = lo.min(a);
        hi = hi.max(a);
        top = top.max(p);
    }
    let hi = if hi > lo { hi } else { lo + 1.0 };
    let fig = AngleFigure {
        title: format!("{}: verified peak |h| against the angle", spec.name),
        series: series.into_iter().take(MAX_SERIES).collect(),
        x: (lo, hi),
        top,
    };
    draw_files(dir, "peak_vs_angle", (1000, 700), &fig)
}

/// The peak-against-angle figure.
struct AngleFigure {
    title: String,
    series: Vec<(String, Vec<(f64, f64)>)>,
    x: (f64, f64),
    top: f64,
}

impl Figure for AngleFigure {
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> Result<(), String> {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        area.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&area)
            .caption(&self.title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(self.x.0..self.x.1, 0.0..self.top * 1.08)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("angle (deg)")
            .y_desc("peak |h| (N·m·s)")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(err)?;
        for (k, (label, pts)) in self.series.iter().enumerate() {
            let c = Palette99::pick(k).to_rgba();
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                .map_err(err)?
                .label(label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled())))
                .map_err(err)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(err)?;
        area.present().map_err(err)?;
        Ok(())
    }
}

/// A figure drawable on any plotters backend.
trait Figure {
    /// Draw into `area`.
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Draw `fig` twice, `stem.svg` and `stem.png` in `dir`; returns both.
fn draw_files(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    fig: &impl Figure,
) -> Result<Vec<PathBuf>, ZpmError> {
    register_font();
    let wrap = |path: &Path, e: String| ZpmError::Write {
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    };
    std::fs::create_dir_all(dir).map_err(|e| wrap(dir, e.to_string()))?;
    let svg_path = dir.join(format!("{stem}.svg"));
    let mut svg = String::new();
    fig.draw(SVGBackend::with_string(&mut svg, size).into_drawing_area())
        .map_err(|e| wrap(&svg_path, e))?;
    write_atomic(&svg_path, svg.as_bytes())?;
    let png_path = dir.join(format!("{stem}.png"));
    let partial = dir.join(format!("{stem}.partial.png"));
    fig.draw(BitMapBackend::new(&partial, size).into_drawing_area())
        .map_err(|e| wrap(&png_path, e))?;
    std::fs::rename(&partial, &png_path).map_err(|e| wrap(&png_path, e.to_string()))?;
    Ok(vec![png_path, svg_path])
}

/// A sweep's section of `REPORT.md`: its description, the share verified,
/// the verdicts on the bound, the search answers, the figures (under
/// `rel`, the sweeps' folder relative to the report).
pub fn report_section(
    spec: &SweepSpec,
    records: &BTreeMap<usize, CaseRecord>,
    rel: &str,
) -> String {
    let n = records.len();
    let ok = records.values().filter(|r| r.converged()).count();
    let mut s = format!("### `{}`\n\n", spec.name);
    if let Some(d) = &spec.description {
        s += &format!("{d}\n\n");
    }
    s += &format!(
        "{n} cases, {ok} converged and verified. Every case: `{rel}/{}/summary.md`, `cases.jsonl`.\n\n",
        spec.name
    );
    if spec.search.is_some() {
        s += &case_table(spec, records).replace("## Cases\n\n", "");
        return s + "\n";
    }
    // Verdicts on the analytic bound, per value of the first axis.
    let first = spec
        .axes
        .first()
        .map(|a| a.key.as_str())
        .unwrap_or_default();
    let mut by: BTreeMap<String, [usize; 4]> = BTreeMap::new();
    let mut worst: Option<&CaseRecord> = None;
    for r in records.values() {
        let k = r.values.get(first).map_or("–".into(), cell);
        let slot = match r.verdict {
            Some(crate::report::audit::Verdict::Tight) => 0,
            Some(crate::report::audit::Verdict::Conservative) => 1,
            Some(crate::report::audit::Verdict::NotSufficient) => 2,
            _ => 3,
        };
        by.entry(k).or_default()[slot] += 1;
        if r.converged() && worst.is_none_or(|w| r.ratio > w.ratio) {
            worst = Some(r);
        }
    }
    s += &format!(
        "| {first} | tight (0.5 %) | conservative | not sufficient | no verified path |\n|---|---:|---:|---:|---:|\n"
    );
    for (k, c) in &by {
        s += &format!("| {k} | {} | {} | {} | {} |\n", c[0], c[1], c[2], c[3]);
    }
    if let Some(w) = worst
        && w.ratio.is_some_and(|x| x > 1.0)
    {
        s += &format!(
            "\nThe bound falls furthest short at {}: the verified path needs {} N·m·s per gyro, the bound gives {} ({:+.1} %).\n",
            w.values,
            num(w.per_gyro_peak_nms, 2),
            num(w.bound_nms, 2),
            100.0 * (w.ratio.unwrap_or(1.0) - 1.0)
        );
    }
    let seeded: Vec<String> = records
        .values()
        .filter_map(|r| {
            let sd = r.seeded.as_ref()?;
            Some(format!(
                "{} (from {}: {:.2} → {})",
                r.case,
                sd.from,
                sd.objective_before,
                num(r.objective, 2)
            ))
        })
        .collect();
    if !seeded.is_empty() {
        s += &format!(
            "\nRe-solved from a shorter case's path held at the start (a path of the longer case with the shorter one's objective; `summary.md`): cases {}.\n",
            seeded.join(", ")
        );
    }
    let beaten = super::duration::beaten(spec, records);
    if !beaten.is_empty() {
        let cases: Vec<String> = beaten
            .iter()
            .map(|b| format!("{} (by {})", b.case, b.by))
            .collect();
        s += &format!(
            "\nLocal optima proved by a shorter case (its path held at the start is a path of the longer one, with a lower objective; `summary.md`): cases {}.\n",
            cases.join(", ")
        );
    }
    s += "\n";
    let dir = format!("{rel}/{}", spec.name);
    let mut pngs = Vec::new();
    if spec.map.is_some() {
        let groups = spec
            .axes
            .iter()
            .filter(|a| {
                spec.map
                    .as_ref()
                    .is_some_and(|m| m.x != a.key && m.y != a.key)
            })
            .map(|a| a.values.len())
            .product::<usize>();
        if groups <= 1 {
            pngs.push("map.png".to_string());
        } else {
            pngs.extend((0..groups.min(MAX_MAPS)).map(|k| format!("map-{k}.png")));
        }
    }
    if spec.axes.iter().any(|a| a.key == "maneuver.angle_deg") {
        pngs.push("peak_vs_angle.png".into());
    }
    for p in pngs {
        s += &format!("![{p}]({dir}/{p})\n\n");
    }
    s
}
