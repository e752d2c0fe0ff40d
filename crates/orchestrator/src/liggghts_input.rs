//! The LIGGGHTS input of `cosim bench dem --versus liggghts`: a script and
//! a data file that put our settled bench bed (the same positions, radii
//! and velocities) in the same closed box with the same material, contact
//! laws, time step, gravity and Verlet skin, then step it as the bench
//! does: one untimed step, the timed steps, and a closing `run 0` that
//! counts the contacts.
//!
//! Atom type 1 is the soil, type 2 the container's walls. Hertz–Mindlin
//! with tangential history is LIGGGHTS' `model hertz tangential history`;
//! our constant directional torque is its `rolling_friction cdt`. LIGGGHTS
//! takes Young's modulus (E = 2G(1+ν)) where we take the shear modulus.

use cosim_dem::bed::{BedSpec, Snapshot};
use cosim_dem::{NormalModel, RollingModel};
use std::fmt::Write;

/// The script's file name, next to [`DATA_FILE`].
pub const SCRIPT_FILE: &str = "in.versus";
/// The data file's name (read by the script's `read_data`).
pub const DATA_FILE: &str = "bed.data";
/// The marker of the line the script prints last: the coordination number
/// of the bed at the end (particle–particle contacts per particle, each
/// contact counted at both particles).
pub const COORDINATION_MARKER: &str = "cosim-versus coordination";

/// A bench bed that LIGGGHTS has no counterpart for.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum InputError {
    /// The normal or rolling law has no LIGGGHTS model here.
    #[error("LIGGGHTS has no counterpart here for the {what} law {law:?}")]
    NoCounterpart {
        /// Which law ("normal", "rolling").
        what: &'static str,
        /// The law.
        law: String,
    },
}

/// The contact model words shared by `pair_style gran` and `fix wall/gran`.
fn model_words(spec: &BedSpec) -> Result<String, InputError> {
    let normal = match spec.normal {
        NormalModel::HertzMindlin => "hertz tangential history",
        other => {
            return Err(InputError::NoCounterpart {
                what: "normal",
                law: format!("{other:?}"),
            })
        }
    };
    let rolling = match spec.rolling {
        RollingModel::Cdt => " rolling_friction cdt",
        RollingModel::None => "",
        other => {
            return Err(InputError::NoCounterpart {
                what: "rolling",
                law: format!("{other:?}"),
            })
        }
    };
    Ok(format!("model {normal}{rolling}"))
}

/// The script for `spec`'s bed: neighbour skin `skin` \[m\] (the one our
/// world used), `steps` timed steps.
pub fn script(spec: &BedSpec, skin: f64, steps: usize) -> Result<String, InputError> {
    let model = model_words(spec)?;
    let (soil, wall) = (&spec.material, &spec.wall_material);
    let (pp, pw) = (&spec.pair, &spec.wall_pair);
    let mut s = String::new();
    let mut line = |text: String| {
        s.push_str(&text);
        s.push('\n');
    };
    line(format!(
        "# Written by `cosim bench dem --versus liggghts`: the bench bed of {} particles.",
        spec.count
    ));
    line("units si".into());
    line("atom_style granular".into());
    line("atom_modify map array".into());
    line("boundary f f f".into());
    line("newton off".into());
    line("communicate single vel yes".into());
    // The soil's modulus (E = 4 MPa) is below LIGGGHTS' default floor.
    line("soft_particles yes".into());
    // Split the box across processes in x and y only (the bed is wide and
    // shallow, its upper half empty).
    line("processors * * 1".into());
    line(format!("read_data {DATA_FILE}"));
    line(format!("neighbor {skin} bin"));
    line("neigh_modify every 1 delay 0 check yes".into());
    line(format!(
        "fix youngs all property/global youngsModulus peratomtype {} {}",
        soil.youngs_modulus(),
        wall.youngs_modulus()
    ));
    line(format!(
        "fix poisson all property/global poissonsRatio peratomtype {} {}",
        soil.poisson, wall.poisson
    ));
    for (name, key, soil_soil, soil_wall) in [
        (
            "restitution",
            "coefficientRestitution",
            pp.restitution,
            pw.restitution,
        ),
        ("friction", "coefficientFriction", pp.friction, pw.friction),
        (
            "rolling",
            "coefficientRollingFriction",
            pp.rolling_friction,
            pw.rolling_friction,
        ),
    ] {
        // Rows by type: soil–soil, soil–wall; wall–soil, wall–wall (never
        // met: walls do not touch walls).
        line(format!(
            "fix {name} all property/global {key} peratomtypepair 2 {soil_soil} {soil_wall} {soil_wall} {soil_wall}"
        ));
    }
    line(format!("pair_style gran {model}"));
    line("pair_coeff * *".into());
    line(format!("timestep {}", spec.dt));
    line(format!(
        "fix gravity all gravity {} vector 0 0 -1",
        spec.gravity
    ));
    let (lo, hi) = (spec.container_min, spec.container_max);
    for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
        for (side, at) in [("min", lo[k]), ("max", hi[k])] {
            line(format!(
                "fix wall_{axis}_{side} all wall/gran {model} primitive type 2 {axis}plane {at}"
            ));
        }
    }
    line("fix integrate all nve/sphere".into());
    line("compute contacts all contact/atom".into());
    line("compute contacts_sum all reduce sum c_contacts".into());
    line("variable coordination equal c_contacts_sum/atoms".into());
    line("thermo_style custom step atoms ke".into());
    line("thermo_modify lost error norm no".into());
    line(format!("thermo {steps}"));
    line("run 1".into());
    line(format!("run {steps}"));
    line("thermo_style custom step atoms c_contacts_sum".into());
    line("run 0".into());
    line(format!("print \"{COORDINATION_MARKER} ${{coordination}}\""));
    Ok(s)
}

/// The data file: the container as the box, one atom of type 1 per
/// particle (diameter, density, centre; ids from 1 in the snapshot's
/// order), and their velocities and angular velocities.
pub fn data(spec: &BedSpec, bed: &Snapshot) -> String {
    let mut s = String::with_capacity(160 * (bed.particles.len() + 8));
    let (lo, hi) = (spec.container_min, spec.container_max);
    let _ = writeln!(s, "cosim bench bed ({} particles)\n", bed.particles.len());
    let _ = writeln!(s, "{} atoms", bed.particles.len());
    let _ = writeln!(s, "2 atom types\n");
    for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
        let _ = writeln!(s, "{} {} {axis}lo {axis}hi", lo[k], hi[k]);
    }
    let _ = writeln!(s, "\nAtoms\n");
    let rho = spec.material.density;
    for (i, p) in bed.particles.iter().enumerate() {
        let x = p.position;
        let _ = writeln!(
            s,
            "{} 1 {} {rho} {} {} {}",
            i + 1,
            2.0 * p.radius,
            x.x,
            x.y,
            x.z
        );
    }
    let _ = writeln!(s, "\nVelocities\n");
    for (i, p) in bed.particles.iter().enumerate() {
        let (v, w) = (p.velocity, p.angular_velocity);
        let _ = writeln!(
            s,
            "{} {} {} {} {} {} {}",
            i + 1,
            v.x,
            v.y,
            v.z,
            w.x,
            w.y,
            w.z
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use cosim_dem::bed::ParticleRecord;
    use cosim_dem::bench::bench_spec;
    use nalgebra::Vector3;
    use std::collections::HashMap;

    /// The `property/global` values of a script by key, parsed back.
    fn properties(script: &str) -> HashMap<String, Vec<f64>> {
        script
            .lines()
            .filter_map(|l| {
                let w: Vec<&str> = l.split_whitespace().collect();
                (w.len() > 5 && w[0] == "fix" && w[3] == "property/global").then(|| {
                    let skip = if w[5] == "peratomtypepair" { 7 } else { 6 };
                    let values = w[skip..].iter().map(|v| v.parse().unwrap()).collect();
                    (w[4].to_string(), values)
                })
            })
            .collect()
    }

    /// The words after `head` on the script's lines starting with it.
    fn lines_after<'a>(script: &'a str, head: &str) -> Vec<Vec<&'a str>> {
        script
            .lines()
            .filter_map(|l| l.strip_prefix(head))
            .map(|rest| rest.split_whitespace().collect())
            .collect()
    }

    #[test]
    fn the_script_has_our_material_model_step_skin_and_box() {
        let spec = bench_spec(500);
        let s = script(&spec, 0.004, 50).unwrap();
        let p = properties(&s);
        let e = 2.0 * 1.538e6 * 1.3;
        assert!((p["youngsModulus"][0] - e).abs() < 1e-6 * e);
        assert_eq!(p["youngsModulus"].len(), 2);
        assert_eq!(p["poissonsRatio"], [0.3, 0.3]);
        assert_eq!(p["coefficientRestitution"], [0.66; 4]);
        assert_eq!(p["coefficientFriction"], [0.6; 4]);
        assert_eq!(p["coefficientRollingFriction"], [0.25; 4]);
        let model = "model hertz tangential history rolling_friction cdt";
        assert_eq!(
            lines_after(&s, "pair_style gran "),
            [model.split(' ').collect::<Vec<_>>()]
        );
        let walls = lines_after(&s, "fix wall_");
        assert_eq!(walls.len(), 6);
        let mut planes = Vec::new();
        for w in &walls {
            let text = w.join(" ");
            assert!(
                text.contains(&format!("wall/gran {model} primitive type 2 ")),
                "{text}"
            );
            planes.push((
                w[w.len() - 2].to_string(),
                w[w.len() - 1].parse::<f64>().unwrap(),
            ));
        }
        let (lo, hi) = (spec.container_min, spec.container_max);
        for (k, axis) in ["xplane", "yplane", "zplane"].into_iter().enumerate() {
            assert!(
                planes.contains(&(axis.to_string(), lo[k])),
                "{axis} at {}",
                lo[k]
            );
            assert!(
                planes.contains(&(axis.to_string(), hi[k])),
                "{axis} at {}",
                hi[k]
            );
        }
        assert_eq!(lines_after(&s, "timestep "), [["0.00005"]]);
        assert_eq!(lines_after(&s, "neighbor "), [["0.004", "bin"]]);
        assert_eq!(
            lines_after(&s, "fix gravity all gravity "),
            [["9.81", "vector", "0", "0", "-1"]]
        );
        assert_eq!(lines_after(&s, "run "), [["1"], ["50"], ["0"]]);
        assert!(s.contains("atom_style granular\n"));
        assert!(s.contains("fix integrate all nve/sphere\n"));
    }

    #[test]
    fn laws_without_a_counterpart_are_refused() {
        let mut spec = bench_spec(500);
        spec.rolling = RollingModel::Epsd;
        assert_eq!(
            script(&spec, 0.004, 50),
            Err(InputError::NoCounterpart {
                what: "rolling",
                law: "Epsd".into()
            })
        );
    }

    #[test]
    fn the_data_file_holds_every_particle_as_written() {
        let spec = bench_spec(2);
        let at = |x: f64, r: f64| ParticleRecord {
            id: 7,
            radius: r,
            position: Vector3::new(x, 0.25, 0.125),
            velocity: Vector3::new(0.0, 0.0, -1e-3),
            angular_velocity: Vector3::new(0.5, 0.0, 0.0),
            force: Vector3::zeros(),
            torque: Vector3::zeros(),
        };
        let bed = Snapshot {
            particles: vec![at(0.1, 0.02), at(0.1 + 1.0 / 3.0, 0.0199)],
            ..Default::default()
        };
        let d = data(&spec, &bed);
        assert!(d.contains("\n2 atoms\n2 atom types\n"));
        let hi = spec.container_max;
        assert!(d.contains(&format!("\n0 {} zlo zhi\n", hi[2])));
        let atoms: Vec<Vec<f64>> = d
            .split("Atoms\n\n")
            .nth(1)
            .unwrap()
            .split("\n\nVelocities")
            .next()
            .unwrap()
            .lines()
            .map(|l| l.split(' ').map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(atoms[0], [1.0, 1.0, 0.04, 2203.0, 0.1, 0.25, 0.125]);
        assert_eq!(atoms[1][2], 2.0 * 0.0199);
        assert_eq!(atoms[1][4], 0.1 + 1.0 / 3.0);
        assert!(d.ends_with("\n2 0 0 -0.001 0.5 0 0\n"));
    }
}
