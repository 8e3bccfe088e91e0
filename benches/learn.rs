//! The learned strategy's costs: training the paper's network for 25,000 full-batch epochs on
//! the 3,539 human triplets (paper: ~15 min on an i7; target <= 2 min on the project's
//! 2-core machine), and inference per push (target <= 1 ms).
//!
//! Training runs every epoch (early stopping off) with the default config otherwise (both
//! cores); `SANDSERVO_BENCH_EPOCHS` shortens it (the time is then also scaled to 25,000).
//! Inference is the median of 2,000 single predictions on test contours, through the
//! `PushModel` the controller calls. Needs the human data (`SANDSERVO_REAL_DATA`); without it
//! the training bench uses 3,539 synthetic examples of the same shape and says so.
//!
//! Run: `cargo bench --bench learn`.

use std::ops::ControlFlow;
use std::time::Instant;

use sandservo::controller::Params;
use sandservo::controller::dataset::triplets::read_dir;
use sandservo::controller::policy::PushModel;
use sandservo::learn::{Samples, TrainConfig, train};
use sandservo::scenes::real_data;

const PAPER_EPOCHS: usize = 25_000;

fn samples() -> (Samples, &'static str) {
    let n = Params::default().contour.samples;
    if let Some(dir) = real_data::dir()
        && let Ok(t) = read_dir(&dir.join("triplets"), n)
        && let Ok(s) = Samples::from_triplets(n, &t.pairs, &t.actions)
    {
        return (s, "the human triplets");
    }
    eprintln!("learn bench: real data not found; timing 3,539 synthetic examples instead");
    let mut s = Samples::new(n).expect("N > 0");
    for i in 0..3539 {
        let f = i as f64;
        let c: Vec<[f64; 2]> = (0..n)
            .map(|j| [300.0 + (f * 0.37).sin() * 40.0, 100.0 + 10.0 * j as f64])
            .collect();
        let d: Vec<[f64; 2]> = c.iter().map(|p| [p[0] - 30.0, p[1]]).collect();
        s.push(&c, &d, [c[4][0] + 20.0, c[4][1], d[4][0], d[4][1]])
            .expect("N each");
    }
    (s, "synthetic examples")
}

fn main() {
    let epochs: usize = std::env::var("SANDSERVO_BENCH_EPOCHS")
        .ok()
        .and_then(|e| e.parse().ok())
        .unwrap_or(PAPER_EPOCHS);
    let (data, what) = samples();
    let config = TrainConfig {
        epochs,
        patience_epochs: 0,
        ..TrainConfig::default()
    };
    let t = Instant::now();
    let net = train(
        &data,
        &config,
        None,
        &[],
        &mut |_| ControlFlow::Continue(()),
    )
    .expect("trains");
    let secs = t.elapsed().as_secs_f64();
    let scaled = secs * PAPER_EPOCHS as f64 / epochs as f64;
    println!(
        "training: {epochs} epochs on {} examples ({what}, {} threads): {secs:.1} s, {:.2} ms/epoch, \
         {scaled:.0} s for {PAPER_EPOCHS} epochs (target <= 120 s)",
        data.len(),
        config.threads,
        1e3 * secs / epochs as f64
    );
    let info = net.training().expect("trained");
    let m = info.test_mae_px;
    println!(
        "test MAE px: u_S {:.2} v_S {:.2} u_E {:.2} v_E {:.2} (best epoch {})",
        m.u_s, m.v_s, m.u_e, m.v_e, info.best_epoch
    );
    // Inference per push, through the controller's trait.
    let n = data.contour_samples();
    type Pair = (Vec<[f64; 2]>, Vec<[f64; 2]>);
    let inputs: Vec<Pair> = (0..data.len().min(200))
        .map(|i| {
            let pts: Vec<[f64; 2]> = data.input(i).chunks(2).map(|c| [c[0], c[1]]).collect();
            (pts[..n].to_vec(), pts[n..].to_vec())
        })
        .collect();
    let model: &dyn PushModel = &net;
    let mut times = Vec::with_capacity(2000);
    for k in 0..2000 {
        let (c, d) = &inputs[k % inputs.len()];
        let t = Instant::now();
        let p = model.predict(c, d).expect("predicts");
        times.push(t.elapsed().as_secs_f64());
        std::hint::black_box(p);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "inference per push: median {:.1} us, 99th percentile {:.1} us (target <= 1 ms)",
        1e6 * times[times.len() / 2],
        1e6 * times[times.len() * 99 / 100]
    );
}
