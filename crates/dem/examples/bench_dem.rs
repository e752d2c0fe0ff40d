//! `cargo run --release -p cosim-dem --example bench_dem -- [particles] [threads] [steps]`
fn main() {
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    let n = a.first().copied().unwrap_or(10_000);
    let threads = a.get(1).copied().unwrap_or(1);
    let steps = a.get(2).copied().unwrap_or(200);
    let dir = std::env::temp_dir().join("cosim-dem-bench-cache");
    let r = cosim_dem::bench::run(n, threads, steps, None, &dir).expect("bench");
    println!("{r:#?}");
}
