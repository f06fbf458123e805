//! Figure 10 of the paper, reproduced from `overpaint trace` files: triangles in the canvas and
//! cumulative commit time (CPU seconds) against stroke number, one line per trace. Writes two
//! PNGs.
//!
//! ```text
//! cargo run --release -p tripaint-bench --bin overpaint -- trace flat 500 flat.csv
//! cargo run --release -p tripaint-bench --bin figure10 -- OUT_PREFIX LABEL=flat.csv [LABEL=more.csv ...]
//! ```
//! gives `OUT_PREFIX-triangles.png` and `OUT_PREFIX-time.png`. Labels and axes are drawn with
//! DejaVu Sans from `/usr/share/fonts/truetype/dejavu/` (or the font file in `FIGURE_FONT`).

use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

/// One trace: (stroke, triangles, cumulative CPU seconds) per row.
struct Trace {
    label: String,
    rows: Vec<(f64, f64, f64)>,
}

fn read_trace(label: &str, path: &str) -> Result<Trace, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<f64> = line
            .split(',')
            .map(|v| v.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("{path} line {}: {e}", i + 1))?;
        if f.len() != 5 {
            return Err(format!("{path} line {}: 5 columns expected", i + 1));
        }
        rows.push((f[0], f[1], f[4]));
    }
    Ok(Trace {
        label: label.to_string(),
        rows,
    })
}

/// One chart of `value` (a column of the rows) against stroke number.
fn chart(
    path: &str,
    title: &str,
    y_label: &str,
    traces: &[Trace],
    value: impl Fn(&(f64, f64, f64)) -> f64,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let x_max = traces
        .iter()
        .flat_map(|t| t.rows.iter().map(|r| r.0))
        .fold(1.0, f64::max);
    let y_max = traces
        .iter()
        .flat_map(|t| t.rows.iter().map(&value))
        .fold(1e-9, f64::max);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max * 1.05)?;
    chart
        .configure_mesh()
        .x_desc("stroke")
        .y_desc(y_label)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| {
            if y_max >= 100.0 {
                format!("{v:.0}")
            } else {
                format!("{v:.1}")
            }
        })
        .label_style(("sans-serif", 15))
        .draw()?;
    let colours = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];
    for (i, t) in traces.iter().enumerate() {
        let c = colours[i % colours.len()];
        chart
            .draw_series(LineSeries::new(
                t.rows.iter().map(|r| (r.0, value(r))),
                c.stroke_width(2),
            ))?
            .label(t.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()?;
    root.present()?;
    Ok(())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: figure10 OUT_PREFIX LABEL=TRACE.csv [LABEL=TRACE.csv ...]";
    let Some((prefix, specs)) = args.split_first().filter(|(_, s)| !s.is_empty()) else {
        eprintln!("{usage}");
        std::process::exit(2);
    };
    let font_path = std::env::var("FIGURE_FONT")
        .unwrap_or_else(|_| "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf".into());
    let font = match std::fs::read(&font_path) {
        Ok(bytes) => Box::leak(bytes.into_boxed_slice()),
        Err(e) => {
            eprintln!("figure10: {font_path}: {e}");
            std::process::exit(1);
        }
    };
    if register_font("sans-serif", FontStyle::Normal, font).is_err() {
        eprintln!("figure10: {font_path} is not a font");
        std::process::exit(1);
    }
    let mut traces = Vec::new();
    for spec in specs {
        let Some((label, path)) = spec.split_once('=') else {
            eprintln!("{usage}");
            std::process::exit(2);
        };
        match read_trace(label, path) {
            Ok(t) => traces.push(t),
            Err(e) => {
                eprintln!("figure10: {e}");
                std::process::exit(1);
            }
        }
    }
    let (tri, time) = (
        format!("{prefix}-triangles.png"),
        format!("{prefix}-time.png"),
    );
    let drawn = chart(&tri, "Triangles in the canvas", "triangles", &traces, |r| {
        r.1
    })
    .and_then(|()| {
        chart(
            &time,
            "Cumulative commit time",
            "CPU seconds",
            &traces,
            |r| r.2,
        )
    });
    if let Err(e) = drawn {
        eprintln!("figure10: {e}");
        std::process::exit(1);
    }
    println!("{tri}\n{time}");
}
