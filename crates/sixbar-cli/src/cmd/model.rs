//! `sixbar model`: the robot model of section 2 (nodes, bars, strings, parameters).

use serde::Serialize;
use sixbar_model::{Robot, RobotParams, hull::Hull, node_name};
use std::path::PathBuf;

/// Arguments of `sixbar model`.
#[derive(clap::Args)]
pub struct Args {
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Robot parameters from a TOML file (fields of `RobotParams`; missing ones take the paper's values).
    #[arg(long, value_name = "FILE")]
    robot: Option<PathBuf>,
}

/// Loads robot parameters from a TOML file, or the paper's defaults; validates them (the
/// loader the firmware shares, `sixbar_firmware::options::load_robot`).
pub fn load_robot(path: Option<&std::path::Path>) -> anyhow::Result<Robot> {
    sixbar_firmware::options::load_robot(path)
}

#[derive(Serialize)]
struct NodeOut {
    index: usize,
    name: &'static str,
    position_m: [f64; 3],
}

#[derive(Serialize)]
struct ElementOut {
    index: usize,
    name: String,
    nodes: [usize; 2],
    node_names: [&'static str; 2],
    length_m: f64,
}

#[derive(Serialize)]
struct ModelOut {
    nodes: Vec<NodeOut>,
    bars: Vec<ElementOut>,
    strings: Vec<ElementOut>,
    hull_faces: Vec<[usize; 3]>,
    parameters: RobotParams,
    string_rest_length_m: f64,
    node_radius_m: f64,
    symmetric_equilibrium_residual_m: f64,
}

fn elements(prefix: &str, pairs: &[(usize, usize)], lengths: &[f64]) -> Vec<ElementOut> {
    pairs
        .iter()
        .zip(lengths)
        .enumerate()
        .map(|(i, (&(a, b), &len))| ElementOut {
            index: i,
            name: format!("{prefix}{}", i + 1),
            nodes: [a, b],
            node_names: [node_name(a), node_name(b)],
            length_m: len,
        })
        .collect()
}

/// Runs `sixbar model`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let robot = load_robot(args.robot.as_deref())?;
    let p = *robot.params();
    let hull = Hull::of(robot.nodes())
        .map(|h| h.faces().iter().map(|f| f.sorted()).collect())
        .unwrap_or_default();
    let out = ModelOut {
        nodes: (0..12)
            .map(|i| {
                let n = robot.node(i);
                NodeOut {
                    index: i,
                    name: node_name(i),
                    position_m: [n.x, n.y, n.z],
                }
            })
            .collect(),
        bars: elements("L", robot.bars(), &robot.bar_lengths_m()),
        strings: elements("S", robot.strings(), &robot.string_lengths_m()),
        hull_faces: hull,
        parameters: p,
        string_rest_length_m: p.string_rest_length_m(),
        node_radius_m: p.node_radius_m(),
        symmetric_equilibrium_residual_m: p.symmetric_equilibrium_residual_m(),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!("Nodes (Table 2 pose, metres; paper names are 1-based)");
    println!(
        "  {:>3} {:>4} {:>9} {:>9} {:>9}",
        "idx", "name", "x", "y", "z"
    );
    for n in &out.nodes {
        let [x, y, z] = n.position_m;
        println!("  {:>3} {:>4} {x:>9.4} {y:>9.4} {z:>9.4}", n.index, n.name);
    }
    for (title, list) in [
        ("Bars (eq. 9)", &out.bars),
        ("Strings (corrected Table 1)", &out.strings),
    ] {
        println!("\n{title}");
        println!(
            "  {:>4} {:>9} {:>9} {:>11}",
            "name", "from", "to", "length (m)"
        );
        for e in list {
            println!(
                "  {:>4} {:>4} ({:>2}) {:>4} ({:>2}) {:>11.5}",
                e.name, e.node_names[0], e.nodes[0], e.node_names[1], e.nodes[1], e.length_m
            );
        }
    }
    println!("\nParameters (SI)");
    let j = serde_json::to_value(p)?;
    if let Some(map) = j.as_object() {
        for (k, v) in map {
            println!("  {k:<28} {v}");
        }
    }
    println!(
        "  {:<28} {:.6}",
        "string_rest_length_m", out.string_rest_length_m
    );
    println!(
        "  {:<28} {:.6}",
        "node_radius_m (eq. 25)", out.node_radius_m
    );
    println!(
        "  {:<28} {:.3} m (2d - l; 0 for a symmetric self-equilibrium)",
        "equilibrium residual", out.symmetric_equilibrium_residual_m
    );
    println!(
        "\nConvex-hull faces (resting faces, 0-based): {}",
        out.hull_faces.len()
    );
    Ok(())
}
