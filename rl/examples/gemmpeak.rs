use std::time::Instant;
fn main() {
    for &(m, n, k) in &[(256usize, 256usize, 256usize), (1024, 1024, 1024), (256, 256, 26), (256, 1, 256)] {
        let a = vec![0.5f32; m * k];
        let b = vec![0.25f32; k * n];
        let mut c = vec![0f32; m * n];
        let reps = (2e9 / (2.0 * (m * n * k) as f64)) as usize + 1;
        for par in [gemm::Parallelism::None, gemm::Parallelism::Rayon(2)] {
            let t = Instant::now();
            for _ in 0..reps {
                unsafe {
                    gemm::gemm(
                        m,
                        n,
                        k,
                        c.as_mut_ptr(),
                        1,
                        n as isize,
                        false,
                        a.as_ptr(),
                        1,
                        k as isize,
                        b.as_ptr(),
                        1,
                        n as isize,
                        1.0,
                        1.0,
                        false,
                        false,
                        false,
                        par,
                    );
                }
            }
            let s = t.elapsed().as_secs_f64();
            println!("{m}x{n}x{k} {:?}: {:.1} GFLOP/s", par, 2.0 * (m * n * k * reps) as f64 / s / 1e9);
        }
    }
}
