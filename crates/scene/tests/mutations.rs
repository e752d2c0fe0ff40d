//! A generator of mutated scenes: every key of the shipped small scene (plus
//! a `[checkpoint]` section, an `[ensemble]` section, `bed.settle_friction`, `bed.wall_friction` and
//! `bed.run_footprint`) is deleted, retyped, set to NaN/∞/huge/negative/
//! zero/tiny values, arrays get one item more (refused for fixed-length
//! vectors), names get a comma and a newline (refused), unknown keys are
//! added, and values beyond a physical limit are set (a negative Poisson
//! ratio, an inertia beyond m R²: refused). Every mutation must either load or be refused with an error that
//! names the mutated key path; none may panic. The table of outcomes is
//! printed (`cargo test -p cosim-scene --test mutations -- --nocapture`).

use std::path::Path;

use toml::Value;

/// The small scene, with the optional sections it leaves out added so their
/// keys are mutated too.
fn base() -> (String, Value) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sphere_drop_small.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let mut value: Value = toml::from_str(&text).unwrap();
    let checkpoint: Value = toml::from_str("every_steps = 500\nevery_seconds = 600.0").unwrap();
    value
        .as_table_mut()
        .unwrap()
        .insert("checkpoint".into(), checkpoint);
    let ensemble: Value = toml::from_str("seeds = [1, 2, 3]").unwrap();
    value
        .as_table_mut()
        .unwrap()
        .insert("ensemble".into(), ensemble);
    set_bed_key(&mut value, "settle_friction", "0.3");
    set_bed_key(&mut value, "wall_friction", "0.0");
    set_bed_key(
        &mut value,
        "run_footprint",
        "[[-0.04, -0.04], [0.04, 0.04]]",
    );
    (text, value)
}

/// Sets `bed.KEY` of a scene to the TOML value written as `toml_value`.
fn set_bed_key(scene: &mut Value, key: &str, toml_value: &str) {
    let parsed: Value = toml::from_str(&format!("x = {toml_value}")).unwrap();
    scene["bed"]
        .as_table_mut()
        .unwrap()
        .insert(key.into(), parsed["x"].clone());
}

/// Every leaf key path of a TOML value, with its value, e.g. `bodies[0].mass`.
fn leaves(v: &Value, path: String, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Table(t) => {
            for (k, x) in t {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                leaves(x, p, out);
            }
        }
        Value::Array(a) if a.iter().all(|x| x.is_table()) && !a.is_empty() => {
            for (i, x) in a.iter().enumerate() {
                leaves(x, format!("{path}[{i}]"), out);
            }
        }
        _ => out.push((path, v.clone())),
    }
}

fn tables(v: &Value, path: String, out: &mut Vec<String>) {
    match v {
        Value::Table(t) => {
            out.push(path.clone());
            for (k, x) in t {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                tables(x, p, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                if x.is_table() {
                    tables(x, format!("{path}[{i}]"), out);
                }
            }
        }
        _ => {}
    }
}

/// The value at a key path, mutably.
fn at<'a>(v: &'a mut Value, path: &str) -> &'a mut Value {
    let mut cur = v;
    for part in path.split('.').filter(|p| !p.is_empty()) {
        let (key, idx) = match part.find('[') {
            Some(i) => (
                &part[..i],
                Some(part[i + 1..part.len() - 1].parse::<usize>().unwrap()),
            ),
            None => (part, None),
        };
        cur = cur.get_mut(key).unwrap();
        if let Some(i) = idx {
            cur = cur.get_mut(i).unwrap();
        }
    }
    cur
}

fn remove(v: &mut Value, path: &str) {
    let (parent, key) = path.rsplit_once('.').unwrap_or(("", path));
    if let Value::Table(t) = at(v, parent) {
        t.remove(key);
    }
}

#[derive(Default)]
struct Tally {
    loaded: usize,
    refused: usize,
}

fn check(
    name: &str,
    key: &str,
    v: &Value,
    must_fail: bool,
    tally: &mut Tally,
    table: &mut Vec<String>,
) {
    let text = toml::to_string(v).unwrap();
    let dir = std::env::temp_dir().join(format!("cosim-mutations-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Tests run in parallel: one file per check.
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let path = dir.join(format!("scene-{n}.toml"));
    std::fs::write(&path, &text).unwrap();
    let result = std::panic::catch_unwind(|| cosim_scene::load(&path));
    let _ = std::fs::remove_file(&path);
    let result = result.unwrap_or_else(|_| panic!("{name} on {key}: load panicked"));
    match result {
        Ok(_) => {
            assert!(!must_fail, "{name} on {key}: accepted, must be refused");
            tally.loaded += 1;
            table.push(format!("{key:<45} {name:<12} loaded"));
        }
        Err(e) => {
            let msg = e.to_string();
            let leaf = key.rsplit('.').next().unwrap();
            let parent = key.rsplit_once('.').map(|p| p.0).unwrap_or(key);
            let names_it = msg.contains(key) || msg.contains(leaf) || msg.contains(parent);
            assert!(
                names_it,
                "{name} on {key}: error does not name the key: {msg}"
            );
            tally.refused += 1;
            table.push(format!(
                "{key:<45} {name:<12} refused: {}",
                msg.lines().last().unwrap_or("").trim()
            ));
        }
    }
}

#[test]
fn every_mutated_scene_loads_or_is_refused_naming_its_key() {
    let (_, scene) = base();
    let mut keys = Vec::new();
    leaves(&scene, String::new(), &mut keys);
    let mut tally = Tally::default();
    let mut table = Vec::new();
    let mut mutations = 0;
    for (key, value) in &keys {
        let numeric = value.is_float()
            || value.is_integer()
            || value
                .as_array()
                .is_some_and(|a| a.iter().all(|x| x.is_float() || x.is_integer()));
        let mut variants: Vec<(&str, Value, bool)> = vec![
            ("deleted", Value::Boolean(false), false),
            ("wrong_type", Value::Boolean(true), true),
        ];
        if numeric {
            let fill = |x: f64| match value {
                Value::Array(a) => Value::Array(a.iter().map(|_| Value::Float(x)).collect()),
                Value::Integer(_) if x.is_finite() && x.fract() == 0.0 && x.abs() < 9e18 => {
                    Value::Integer(x as i64)
                }
                _ => Value::Float(x),
            };
            variants.push(("nan", fill(f64::NAN), !matches!(value, Value::Integer(_))));
            variants.push((
                "infinite",
                fill(f64::INFINITY),
                !matches!(value, Value::Integer(_)),
            ));
            variants.push(("huge", fill(1e300), true));
            variants.push(("negative", fill(-1.0), false));
            variants.push(("zero", fill(0.0), false));
            variants.push(("tiny", fill(1e-300), false));
        }
        if let Value::Array(a) = value {
            // One element more: a fixed-length vector (gravity, a position)
            // must be refused, not cut.
            let mut longer = a.clone();
            if let Some(first) = a.first() {
                longer.push(first.clone());
                let fixed =
                    key == "gravity" || key.ends_with("position") || key.ends_with("velocity");
                variants.push(("extra_item", Value::Array(longer), fixed));
            }
        }
        if value.is_str() && key.ends_with("name") {
            // A name that would break the CSV header.
            variants.push(("csv_breaking", Value::String("a,b\nc".into()), true));
        }
        for (name, replacement, must_fail) in variants {
            let mut v = scene.clone();
            if name == "deleted" {
                remove(&mut v, key);
            } else {
                *at(&mut v, key) = replacement;
            }
            check(name, key, &v, must_fail, &mut tally, &mut table);
            mutations += 1;
        }
    }
    let mut tbls = Vec::new();
    tables(&scene, String::new(), &mut tbls);
    for t in &tbls {
        let mut v = scene.clone();
        if let Value::Table(tt) = at(&mut v, t) {
            tt.insert("unknown_key".into(), Value::Integer(1));
        }
        let key = if t.is_empty() {
            "unknown_key".to_string()
        } else {
            format!("{t}.unknown_key")
        };
        check("unknown_key", &key, &v, true, &mut tally, &mut table);
        mutations += 1;
    }
    // Referential mutations: unknown material and body names.
    for (key, bad) in [
        ("particles.material", "sand"),
        ("bodies[0].material", "steal"),
        ("interactions[1].materials", "x"),
    ] {
        let mut v = scene.clone();
        match at(&mut v, key) {
            Value::Array(a) => a[0] = Value::String(bad.into()),
            slot => *slot = Value::String(bad.into()),
        }
        check("unknown_ref", key, &v, true, &mut tally, &mut table);
        mutations += 1;
    }
    // Values of the right type and sign that no run can use (issue 23): a
    // negative Poisson ratio (outside the Rayleigh-time fit; -0.99 stopped
    // the small scene at step 1750), a moment of inertia 1000 times what
    // the steel sphere's radius allows (m R² = 3.19e-4 kg·m²).
    for (key, bad) in [
        ("materials[0].poisson", "-0.5"),
        ("materials[1].poisson", "-0.99"),
        ("bodies[0].inertia", "[1.276e-1, 1.276e-1, 1.276e-1]"),
    ] {
        let mut v = scene.clone();
        *at(&mut v, key) = toml::from_str::<Value>(&format!("x = {bad}")).unwrap()["x"].clone();
        check("beyond_limit", key, &v, true, &mut tally, &mut table);
        mutations += 1;
    }
    println!("{}", table.join("\n"));
    println!(
        "{mutations} mutations: {} loaded, {} refused",
        tally.loaded, tally.refused
    );
    assert!(mutations >= 200, "only {mutations} mutations");
    assert!(
        tally.refused > tally.loaded,
        "most mutations must be refused"
    );
}

#[test]
fn a_target_packing_is_range_checked_and_excludes_a_settle_friction() {
    let (_, scene) = base();
    let mut tally = Tally::default();
    let mut table = Vec::new();
    let key = "bed.target_packing_fraction";
    let with = |phi: f64, keep_friction: bool| {
        let mut v = scene.clone();
        let bed = v["bed"].as_table_mut().unwrap();
        if !keep_friction {
            bed.remove("settle_friction");
        }
        bed.insert("target_packing_fraction".into(), Value::Float(phi));
        v
    };
    check(
        "in_range",
        key,
        &with(0.58, false),
        false,
        &mut tally,
        &mut table,
    );
    assert_eq!(tally.loaded, 1, "{table:?}");
    for (name, phi) in [("too_dense", 0.9), ("too_loose", 0.1), ("nan", f64::NAN)] {
        check(name, key, &with(phi, false), true, &mut tally, &mut table);
    }
    check(
        "with_friction",
        key,
        &with(0.58, true),
        true,
        &mut tally,
        &mut table,
    );
    println!("{}", table.join("\n"));
    assert_eq!(tally.refused, 4);
}

#[test]
fn a_run_footprint_must_lie_inside_the_container() {
    let (_, scene) = base();
    let mut tally = Tally::default();
    let mut table = Vec::new();
    let key = "bed.run_footprint";
    let with = |f: &str| {
        let mut v = scene.clone();
        set_bed_key(&mut v, "run_footprint", f);
        v
    };
    check(
        "inside",
        key,
        &with("[[-0.05, -0.02], [0.03, 0.05]]"),
        false,
        &mut tally,
        &mut table,
    );
    for (name, f) in [
        ("outside_x", "[[-0.06, -0.04], [0.04, 0.04]]"),
        ("outside_y", "[[-0.04, -0.04], [0.04, 0.07]]"),
        ("empty", "[[0.02, -0.04], [0.02, 0.04]]"),
        ("reversed", "[[0.04, -0.04], [-0.04, 0.04]]"),
    ] {
        check(name, key, &with(f), true, &mut tally, &mut table);
    }
    println!("{}", table.join("\n"));
    assert_eq!((tally.loaded, tally.refused), (1, 4), "{table:?}");
}

#[test]
fn ensemble_seeds_are_distinct_bed_seeds() {
    let (_, scene) = base();
    let mut tally = Tally::default();
    let mut table = Vec::new();
    let key = "ensemble.seeds";
    let with = |seeds: &str| {
        let mut v = scene.clone();
        v["ensemble"] = toml::from_str(&format!("seeds = {seeds}")).unwrap();
        v
    };
    check(
        "three",
        key,
        &with("[1, 2, 3]"),
        false,
        &mut tally,
        &mut table,
    );
    check("one", key, &with("[0]"), false, &mut tally, &mut table);
    for (name, seeds) in [
        ("empty", "[]"),
        ("repeated", "[1, 4, 1]"),
        ("negative", "[1, -2]"),
        ("fraction", "[1.5]"),
        ("text", "[\"one\"]"),
    ] {
        check(name, key, &with(seeds), true, &mut tally, &mut table);
    }
    let mut no_bed = with("[1, 2]");
    no_bed.as_table_mut().unwrap().remove("bed");
    check("no_bed", "ensemble", &no_bed, true, &mut tally, &mut table);
    println!("{}", table.join("\n"));
    assert_eq!((tally.loaded, tally.refused), (2, 6), "{table:?}");
}
