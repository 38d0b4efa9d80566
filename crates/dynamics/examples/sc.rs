fn main() {
    let n = 20_000_000;
    let mut acc = 0.0;
    let t = std::time::Instant::now();
    for i in 0..n {
        let x = i as f64 * 1e-5;
        let (s, c) = armctl_dynamics::trig::sin_cos(x);
        acc += s + c;
    }
    println!("fast {:?} {}", t.elapsed() / n as u32, acc);
    let mut acc = 0.0;
    let t = std::time::Instant::now();
    for i in 0..n {
        let x = i as f64 * 1e-5;
        let (s, c) = std::hint::black_box(x).sin_cos();
        acc += s + c;
    }
    println!("std  {:?} {}", t.elapsed() / n as u32, acc);
}
