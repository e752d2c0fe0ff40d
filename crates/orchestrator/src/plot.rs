//! PNG plots of runs, sweeps and studies, drawn with `plotters` on its bitmap
//! backend. Text uses DejaVu Sans embedded in the binary (the `dejavu`
//! crate), registered once for plotters' `sans-serif` family, so plots render
//! the same on machines without system fonts.

use std::path::Path;
use std::sync::Once;

use cosim_scene::Scene;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use crate::atomic_file;
use crate::metrics::G0;

/// Plot size in pixels.
const SIZE: (u32, u32) = (1000, 640);

/// Registers the embedded font the first time a plot is drawn.
fn ensure_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let regular = dejavu::sans::regular();
        let bold = dejavu::sans::bold();
        for family in ["sans-serif", "serif", "monospace"] {
            if register_font(family, FontStyle::Normal, regular).is_err()
                || register_font(family, FontStyle::Bold, bold).is_err()
            {
                tracing::warn!("the embedded DejaVu font could not be registered");
            }
        }
    });
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// One colour per series, distinct for the first dozen.
/// The series labels, boxed in the upper right corner.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(err)
}

fn colour(i: usize) -> RGBColor {
    const C: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    C[i % C.len()]
}

/// A tick label: four significant digits, exponent form outside [1e-3, 1e4).
fn tidy(x: f64) -> String {
    if x == 0.0 {
        return "0".into();
    }
    let a = x.abs();
    if (1e-3..1e4).contains(&a) {
        let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{x:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{x:.2e}")
    }
}

/// A log-axis label: `1e-4` for whole decades, else [`tidy`].
fn decade_label(y: f64) -> String {
    let l = y.log10();
    if (l - l.round()).abs() < 1e-9 && !(1e-3..1e4).contains(&y) {
        format!("1e{}", l.round() as i32)
    } else {
        tidy(y)
    }
}

/// The enclosing whole decades of a positive range, for log axes.
fn decades(lo: f64, hi: f64) -> (f64, f64) {
    (
        10f64.powf(lo.log10().floor()),
        10f64.powf(hi.log10().ceil()),
    )
}

/// `[lo, hi]` of finite values, widened by a margin and never empty.
fn span(values: impl Iterator<Item = f64>, margin: f64) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = if hi > lo {
        margin * (hi - lo)
    } else {
        0.5 * lo.abs().max(1e-12)
    };
    (lo - pad, hi + pad)
}

/// The deceleration history of a run's impact body from its `bodies.csv`:
/// (t \[s\], contact force along the up axis / (m g₀) \[g\]). `None` when the
/// scene has no body with a contact shape.
pub fn deceleration_curve(scene: &Scene, dir: &Path) -> Result<Option<Vec<(f64, f64)>>, String> {
    let Some(body) = scene.bodies.iter().find(|b| b.shape.is_some()) else {
        return Ok(None);
    };
    let g = scene.gravity;
    let n = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    let up = if n > 0.0 {
        [-g[0] / n, -g[1] / n, -g[2] / n]
    } else {
        [0.0, 0.0, 1.0]
    };
    let path = dir.join("bodies.csv");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| format!("{}: no column {name}", path.display()))
    };
    let it = col("t")?;
    let f = [
        col(&format!("{}_fx", body.name))?,
        col(&format!("{}_fy", body.name))?,
        col(&format!("{}_fz", body.name))?,
    ];
    let mut curve = Vec::new();
    for line in lines {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect();
        if v.len() != header.len() {
            continue;
        }
        let force = v[f[0]] * up[0] + v[f[1]] * up[1] + v[f[2]] * up[2];
        curve.push((v[it], force / (body.mass * G0)));
    }
    Ok(Some(curve))
}

/// Writes `dir/deceleration.png` for a run; false when the scene has no
/// impact body.
pub fn run_deceleration_png(scene: &Scene, dir: &Path) -> Result<bool, String> {
    let Some(curve) = deceleration_curve(scene, dir)? else {
        return Ok(false);
    };
    let title = format!("{}: deceleration of the impacting body", scene.name);
    curves_png(
        &dir.join("deceleration.png"),
        &title,
        &[(String::new(), curve)],
        scene.output.reference_peak_g,
    )?;
    Ok(true)
}

/// Overlaid deceleration curves (t \[s\], a \[g\]), each with its legend label
/// (an empty label draws no legend entry), and a horizontal line at the
/// measured peak when given.
/// The file is replaced whole ([`atomic_file`]).
pub fn curves_png(
    path: &Path,
    title: &str,
    curves: &[(String, Vec<(f64, f64)>)],
    reference_g: Option<f64>,
) -> Result<(), String> {
    atomic_file::write_with(path, |tmp| {
        draw_decelerations_png(tmp, title, curves, None, reference_g)
    })
    .map_err(err)
}

/// A mean deceleration curve with its confidence band, drawn over the
/// curves it is the mean of.
pub struct MeanCurve {
    /// Legend label of the mean line.
    pub label: String,
    /// Legend label of the band.
    pub band_label: String,
    /// (t \[s\], mean \[g\], band half-width \[g\]); a half-width that is
    /// not finite draws no band at that time.
    pub points: Vec<(f64, f64, f64)>,
}

/// The deceleration curves of an ensemble's runs (thin lines), their mean
/// (thick black) with its band (shaded), and the measured peak when given.
/// The file is replaced whole ([`atomic_file`]).
pub fn ensemble_png(
    path: &Path,
    title: &str,
    curves: &[(String, Vec<(f64, f64)>)],
    mean: &MeanCurve,
    reference_g: Option<f64>,
) -> Result<(), String> {
    atomic_file::write_with(path, |tmp| {
        draw_decelerations_png(tmp, title, curves, Some(mean), reference_g)
    })
    .map_err(err)
}

/// Draws [`curves_png`] (no mean) or [`ensemble_png`] into the file at `path`.
fn draw_decelerations_png(
    path: &Path,
    title: &str,
    curves: &[(String, Vec<(f64, f64)>)],
    mean: Option<&MeanCurve>,
    reference_g: Option<f64>,
) -> Result<(), String> {
    ensure_font();
    let (t0, t1) = span(curves.iter().flat_map(|(_, c)| c.iter().map(|p| p.0)), 0.0);
    let band_edges = mean
        .iter()
        .flat_map(|m| m.points.iter().flat_map(|p| [p.1 - p.2, p.1 + p.2]));
    let (a0, a1) = span(
        curves
            .iter()
            .flat_map(|(_, c)| c.iter().map(|p| p.1))
            .chain(band_edges)
            .chain(reference_g),
        0.08,
    );
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(t0 * 1e3..t1 * 1e3, a0.min(0.0)..a1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("time [ms]")
        .y_desc("deceleration [g]")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .x_label_formatter(&|x: &f64| tidy(*x))
        .y_label_formatter(&|y: &f64| tidy(*y))
        .draw()
        .map_err(err)?;
    let mut legend = false;
    if let Some(m) = mean {
        let band: Vec<(f64, f64, f64)> = m
            .points
            .iter()
            .filter(|p| p.1.is_finite() && p.2.is_finite())
            .map(|&(t, a, h)| (t * 1e3, a - h, a + h))
            .collect();
        if !band.is_empty() {
            let outline: Vec<(f64, f64)> = band
                .iter()
                .map(|p| (p.0, p.2))
                .chain(band.iter().rev().map(|p| (p.0, p.1)))
                .collect();
            let fill = RGBColor(120, 120, 120).mix(0.35);
            chart
                .draw_series(std::iter::once(Polygon::new(outline, fill.filled())))
                .map_err(err)?
                .label(m.band_label.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], fill.filled()));
            legend = true;
        }
    }
    let width = if mean.is_some() { 1 } else { 2 };
    for (i, (label, c)) in curves.iter().enumerate() {
        let style = colour(i).stroke_width(width);
        let series = chart
            .draw_series(LineSeries::new(
                c.iter()
                    .filter(|p| p.1.is_finite())
                    .map(|p| (p.0 * 1e3, p.1)),
                style,
            ))
            .map_err(err)?;
        if !label.is_empty() {
            legend = true;
            series
                .label(label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
    }
    if let Some(m) = mean {
        let style = BLACK.stroke_width(3);
        chart
            .draw_series(LineSeries::new(
                m.points
                    .iter()
                    .filter(|p| p.1.is_finite())
                    .map(|p| (p.0 * 1e3, p.1)),
                style,
            ))
            .map_err(err)?
            .label(m.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        legend = true;
    }
    if let Some(r) = reference_g {
        let style = BLACK.stroke_width(2);
        chart
            .draw_series(DashedLineSeries::new(
                [(t0 * 1e3, r), (t1 * 1e3, r)],
                8,
                6,
                style,
            ))
            .map_err(err)?
            .label(format!("measured {r} g"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((t0 * 1e3 + 0.02 * (t1 - t0) * 1e3, r))
                    + Text::new(
                        format!("measured {r} g"),
                        (0, -24),
                        ("sans-serif", 18).into_font().color(&BLACK),
                    ),
            ))
            .map_err(err)?;
        legend = true;
    }
    if legend {
        draw_legend(&mut chart)?;
    }
    root.present().map_err(err)
}

/// One metric against a swept parameter: points (x, y) joined by a line.
/// With `ticks`, x is the index into `ticks` and the axis shows those labels
/// (parameters that are not numbers).
/// The file is replaced whole ([`atomic_file`]).
/// `bars` holds (x, low, high) per point that has an interval (an
/// ensemble's 95 % interval of its mean), drawn as error bars.
pub fn metric_png(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    points: &[(f64, f64)],
    bars: &[(f64, f64, f64)],
    ticks: Option<&[String]>,
) -> Result<(), String> {
    atomic_file::write_with(path, |tmp| {
        draw_metric_png(tmp, title, x_desc, y_desc, points, bars, ticks)
    })
    .map_err(err)
}

/// Draws [`metric_png`] into the file at `path`.
fn draw_metric_png(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    points: &[(f64, f64)],
    bars: &[(f64, f64, f64)],
    ticks: Option<&[String]>,
) -> Result<(), String> {
    ensure_font();
    let (x0, x1) = span(points.iter().map(|p| p.0), 0.08);
    let (y0, y1) = span(
        points
            .iter()
            .map(|p| p.1)
            .chain(bars.iter().flat_map(|b| [b.1, b.2])),
        0.12,
    );
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(84)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    let tick_text = |x: &f64| match ticks {
        Some(t) => {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < t.len() {
                t[i as usize].clone()
            } else {
                String::new()
            }
        }
        None => tidy(*x),
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .x_label_formatter(&tick_text)
        .y_label_formatter(&|y: &f64| tidy(*y));
    if let Some(t) = ticks {
        mesh.x_labels(4 * t.len().max(1) + 1);
    }
    mesh.draw().map_err(err)?;
    let style = colour(0).stroke_width(2);
    chart
        .draw_series(LineSeries::new(points.iter().copied(), style))
        .map_err(err)?;
    chart
        .draw_series(
            points
                .iter()
                .map(|&p| Circle::new(p, 5, colour(0).filled())),
        )
        .map_err(err)?;
    // Each bar: the interval as a vertical line, capped at both ends.
    let cap = 0.01 * (x1 - x0);
    let bar_style = colour(0).stroke_width(2);
    chart
        .draw_series(bars.iter().flat_map(|&(x, lo, hi)| {
            [
                vec![(x, lo), (x, hi)],
                vec![(x - cap, lo), (x + cap, lo)],
                vec![(x - cap, hi), (x + cap, hi)],
            ]
            .map(|p| PathElement::new(p, bar_style))
        }))
        .map_err(err)?;
    root.present().map_err(err)
}

/// Wall time against error on log–log axes, one labelled point per setting.
/// Errors of zero (below 1e-12: the reference itself) are drawn at the
/// bottom of the axis.
/// The file is replaced whole ([`atomic_file`]).
pub fn wall_vs_error_png(
    path: &Path,
    title: &str,
    points: &[(String, f64, f64)],
) -> Result<(), String> {
    atomic_file::write_with(path, |tmp| draw_wall_vs_error_png(tmp, title, points)).map_err(err)
}

/// Draws [`wall_vs_error_png`] into the file at `path`.
fn draw_wall_vs_error_png(
    path: &Path,
    title: &str,
    points: &[(String, f64, f64)],
) -> Result<(), String> {
    ensure_font();
    let good: Vec<&(String, f64, f64)> = points
        .iter()
        .filter(|p| p.1.is_finite() && p.1 > 0.0 && p.2.is_finite())
        .collect();
    let positive = |v: f64| v.is_finite() && v > 1e-12;
    let e_min = good
        .iter()
        .map(|p| p.2)
        .filter(|e| positive(*e))
        .fold(f64::INFINITY, f64::min);
    let e_max = good
        .iter()
        .map(|p| p.2)
        .filter(|e| positive(*e))
        .fold(f64::NEG_INFINITY, f64::max);
    let (e0, e1) = if e_min.is_finite() {
        decades(e_min / 2.0, e_max * 2.0)
    } else {
        (1e-4, 1.0)
    };
    let w_min = good.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let w_max = good.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let (w0, w1) = if w_min.is_finite() {
        decades(w_min / 1.2, w_max * 1.2)
    } else {
        (0.1, 10.0)
    };
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(84)
        .build_cartesian_2d((w0..w1).log_scale(), (e0..e1).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("wall time [s]")
        .y_desc("max relative error of the four metrics")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .x_label_formatter(&|x: &f64| tidy(*x))
        .y_label_formatter(&|y: &f64| decade_label(*y))
        .draw()
        .map_err(err)?;
    for (i, p) in good.iter().enumerate() {
        let at = (p.1, if positive(p.2) { p.2 } else { e0 * 1.05 });
        chart
            .draw_series(std::iter::once(Circle::new(at, 6, colour(i).filled())))
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(
                EmptyElement::at(at)
                    + Text::new(
                        p.0.clone(),
                        (9, -7),
                        ("sans-serif", 14).into_font().color(&BLACK),
                    ),
            ))
            .map_err(err)?;
    }
    root.present().map_err(err)
}

/// One metric of a calibration: the target with its 1σ and the fitted
/// value with its standard error, in the metric's unit.
pub struct FitBar {
    pub name: String,
    pub target: f64,
    pub target_sigma: f64,
    pub fitted: f64,
    pub fitted_se: f64,
}

/// Target against fitted metrics, each divided by its target (so metrics
/// of any unit share one axis): the target at 1 with its ±1σ bar, the
/// fitted value with its ±1 standard-error bar, one column per metric.
/// The file is replaced whole ([`atomic_file`]).
pub fn calibration_png(path: &Path, title: &str, bars: &[FitBar]) -> Result<(), String> {
    atomic_file::write_with(path, |tmp| draw_calibration_png(tmp, title, bars)).map_err(err)
}

/// Draws [`calibration_png`] into the file at `path`.
fn draw_calibration_png(path: &Path, title: &str, bars: &[FitBar]) -> Result<(), String> {
    ensure_font();
    let scale = |b: &FitBar| b.target.abs().max(f64::MIN_POSITIVE);
    let ends = bars.iter().flat_map(|b| {
        let s = scale(b);
        [
            (b.target - b.target_sigma) / s,
            (b.target + b.target_sigma) / s,
            (b.fitted - b.fitted_se) / s,
            (b.fitted + b.fitted_se) / s,
        ]
    });
    let (y0, y1) = span(ends, 0.12);
    let x1 = bars.len() as f64 - 0.5;
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(84)
        .build_cartesian_2d(-0.5..x1, y0..y1)
        .map_err(err)?;
    let names: Vec<String> = bars.iter().map(|b| b.name.clone()).collect();
    let tick_text = |x: &f64| {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
            names[i as usize].clone()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .x_desc("metric")
        .y_desc("value / target")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .x_labels(4 * names.len().max(1) + 1)
        .x_label_formatter(&tick_text)
        .y_label_formatter(&|y: &f64| tidy(*y))
        .draw()
        .map_err(err)?;
    for (series, (offset, label)) in [(-0.08, "target ± 1σ"), (0.08, "fitted ± 1 s.e.")]
        .into_iter()
        .enumerate()
    {
        let c = colour(series);
        let points: Vec<(f64, f64, f64)> = bars
            .iter()
            .enumerate()
            .filter_map(|(i, b)| {
                let s = scale(b);
                let (v, e) = if series == 0 {
                    (b.target, b.target_sigma)
                } else {
                    (b.fitted, b.fitted_se)
                };
                v.is_finite().then(|| (i as f64 + offset, v / s, e / s))
            })
            .collect();
        chart
            .draw_series(points.iter().map(|&(x, y, e)| {
                PathElement::new(vec![(x, y - e), (x, y + e)], c.stroke_width(2))
            }))
            .map_err(err)?;
        chart
            .draw_series(
                points
                    .iter()
                    .map(|&(x, y, _)| Circle::new((x, y), 6, c.filled())),
            )
            .map_err(err)?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 10, y), 6, c.filled()));
    }
    draw_legend(&mut chart)?;
    root.present().map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("cosim-plot-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join(name)
    }

    fn is_png(p: &Path) -> bool {
        let b = std::fs::read(p).unwrap();
        b.len() > 2000 && b.starts_with(&[0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A])
    }

    #[test]
    fn plots_are_png_files() {
        let curve: Vec<(f64, f64)> = (0..200)
            .map(|i| {
                let t = i as f64 * 1e-4;
                (t, 1200.0 * (std::f64::consts::PI * t / 0.02).sin().max(0.0))
            })
            .collect();
        let a = tmp("curves.png");
        curves_png(
            &a,
            "pulse",
            &[("e = 0.5".into(), curve.clone())],
            Some(1195.0),
        )
        .unwrap();
        assert!(is_png(&a));
        let e = tmp("ensemble.png");
        let mean = MeanCurve {
            label: "mean".into(),
            band_label: "95 % interval".into(),
            points: curve.iter().map(|&(t, a)| (t, a, 0.05 * a)).collect(),
        };
        ensemble_png(&e, "ensemble", &[("seed 1".into(), curve)], &mean, None).unwrap();
        assert!(is_png(&e));
        let b = tmp("metric.png");
        metric_png(&b, "m", "x", "y", &[(1.0, 2.0), (2.0, 3.0)], &[], None).unwrap();
        assert!(is_png(&b));
        let bars = tmp("metric_bars.png");
        let points = [(1.0, 2.0), (2.0, 3.0)];
        metric_png(&bars, "m", "x", "y", &points, &[(1.0, 1.5, 2.5)], None).unwrap();
        assert!(is_png(&bars));
        assert_ne!(std::fs::read(&b).unwrap(), std::fs::read(&bars).unwrap());
        let c = tmp("study.png");
        wall_vs_error_png(
            &c,
            "study",
            &[("ref".into(), 10.0, 0.0), ("a".into(), 2.0, 0.1)],
        )
        .unwrap();
        assert!(is_png(&c));
    }
}
