//! Training, model files and the learned strategy on small synthetic datasets (no real data
//! needed): training lowers the validation loss, save -> load -> predict is exact, and bad
//! model files are refused with errors that say what is wrong.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sandservo_learn::model_file::{self, ModelMeta, meta_path};
use sandservo_learn::{LearnError, PushNet, Samples, TrainConfig, train};

const N: usize = 10;

/// Pushes that depend on the contours as a human's roughly do: from the current contour's
/// sample `j` toward the near contour's sample `j`, `j` the pair farthest apart, plus noise.
fn synthetic(rows: usize, seed: u64) -> Samples {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut s = Samples::new(N).expect("N > 0");
    for _ in 0..rows {
        let u0 = rng.random_range(250.0..400.0);
        let v0 = rng.random_range(100.0..300.0);
        let depth = rng.random_range(10.0..60.0);
        let centre = rng.random_range(0..N) as f64;
        let current: Vec<[f64; 2]> = (0..N).map(|i| [u0, v0 + 10.0 * i as f64]).collect();
        let near: Vec<[f64; 2]> = (0..N)
            .map(|i| {
                let w = (-((i as f64 - centre) / 2.5).powi(2)).exp();
                [u0 - depth * w, v0 + 10.0 * i as f64]
            })
            .collect();
        let j = centre as usize;
        let push = [
            current[j][0] + 20.0 + rng.random_range(-2.0..2.0),
            current[j][1] + rng.random_range(-2.0..2.0),
            near[j][0] + rng.random_range(-1.0..1.0),
            near[j][1] + rng.random_range(-1.0..1.0),
        ];
        s.push(&current, &near, push).expect("N samples each");
    }
    s
}

fn quick_config(epochs: usize) -> TrainConfig {
    TrainConfig {
        epochs,
        learning_rate: 1e-3,
        eval_every_epochs: 10,
        patience_epochs: 0,
        threads: 2,
        ..TrainConfig::default()
    }
}

fn quiet() -> impl FnMut(&sandservo_learn::Progress) -> ControlFlow<()> {
    |_| ControlFlow::Continue(())
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sandservo-learn-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

#[test]
fn a_short_training_run_lowers_the_validation_loss_and_beats_the_mean() {
    let data = synthetic(400, 1);
    let mut first_val = None;
    let mut last_val = None;
    let net = train(
        &data,
        &quick_config(300),
        None,
        &["synthetic".into()],
        &mut |p| {
            if let Some(v) = p.val_loss {
                first_val.get_or_insert(v);
                last_val = Some(v);
            }
            ControlFlow::Continue(())
        },
    )
    .expect("trains");
    let (first, last) = (first_val.expect("evaluated"), last_val.expect("evaluated"));
    assert!(last < 0.3 * first, "validation loss {first} -> {last}");
    let info = net.training().expect("trained");
    assert_eq!(
        info.samples.train + info.samples.val + info.samples.test,
        400
    );
    assert_eq!((info.samples.train, info.samples.val), (320, 40));
    // The mean push, the best constant: the network must do clearly better on the start u.
    let split = data
        .split(info.config.split, info.config.seed)
        .expect("split");
    let mean_u: f64 =
        split.train.iter().map(|&i| data.output(i)[0]).sum::<f64>() / split.train.len() as f64;
    let const_mae: f64 = split
        .test
        .iter()
        .map(|&i| (data.output(i)[0] - mean_u).abs())
        .sum::<f64>()
        / split.test.len() as f64;
    assert!(
        info.test_mae_px.u_s < 0.5 * const_mae,
        "u_S MAE {} vs the mean's {const_mae}",
        info.test_mae_px.u_s
    );
}

#[test]
fn training_is_reproducible_and_early_stopping_keeps_the_best_epoch() {
    let data = synthetic(200, 2);
    let config = TrainConfig {
        patience_epochs: 30,
        learning_rate: 0.05,
        ..quick_config(2000)
    };
    let a = train(&data, &config, None, &[], &mut quiet()).expect("trains");
    let b = train(&data, &config, None, &[], &mut quiet()).expect("trains");
    let (ia, ib) = (a.training().expect("a"), b.training().expect("b"));
    assert_eq!(ia, ib, "same data, config and seed: same model");
    assert!(
        ia.epochs_run < 2000,
        "a step size of 0.05 overfits 160 examples; early stopping ran {} epochs",
        ia.epochs_run
    );
    assert!(ia.epochs_run - ia.best_epoch >= 30 && ia.best_epoch > 0);
}

#[test]
fn the_learning_rate_is_reduced_on_plateaus_down_to_its_floor() {
    // A step size that overfits 160 examples quickly: the validation loss stops improving, so
    // the schedule reduces the rate by the factor after each plateau of 20 epochs, and never
    // below the floor; training with the schedule is as reproducible as without.
    let data = synthetic(200, 2);
    let config = TrainConfig {
        learning_rate: 0.05,
        lr_decay_factor: 0.5,
        lr_decay_patience_epochs: 20,
        min_learning_rate: 0.05 / 8.0,
        ..quick_config(600)
    };
    let mut rates = Vec::new();
    let a = train(&data, &config, None, &[], &mut |p| {
        rates.push((p.epoch, p.learning_rate, p.best_val_loss));
        ControlFlow::Continue(())
    })
    .expect("trains");
    assert!(
        (rates[0].1 - 0.05).abs() < 1e-12,
        "starts at the configured rate"
    );
    let distinct: Vec<f64> = rates.iter().fold(Vec::new(), |mut v, r| {
        if v.last() != Some(&r.1) {
            v.push(r.1);
        }
        v
    });
    assert_eq!(
        distinct,
        vec![0.05, 0.025, 0.0125, 0.00625],
        "halved at each plateau down to the floor"
    );
    // Each reduction comes after at least 20 epochs without a better validation loss.
    for w in rates.windows(2) {
        if w[1].1 < w[0].1 {
            let epoch = w[0].0;
            let best_before = w[0].2;
            let last_better = rates
                .iter()
                .filter(|r| r.0 <= epoch && r.2 <= best_before)
                .map(|r| r.0)
                .min()
                .expect("the best epoch");
            assert!(epoch - last_better >= 20 - 1, "reduced at epoch {epoch}");
        }
    }
    let b = train(&data, &config, None, &[], &mut quiet()).expect("trains");
    assert_eq!(a.training(), b.training());
    // A factor above 1 or a floor above the rate is refused.
    for bad in [
        TrainConfig {
            lr_decay_factor: 1.5,
            ..config.clone()
        },
        TrainConfig {
            min_learning_rate: 0.1,
            ..config.clone()
        },
    ] {
        let e = train(&data, &bad, None, &[], &mut quiet()).expect_err("refused");
        assert!(
            e.to_string().contains("lr_decay_factor")
                || e.to_string().contains("min_learning_rate"),
            "{e}"
        );
    }
}

#[test]
// "Exact" is the claim: loaded predictions are bit-identical.
#[allow(clippy::float_cmp)]
fn save_load_predict_is_exact() {
    let data = synthetic(200, 3);
    let net = train(
        &data,
        &quick_config(50),
        None,
        &["synthetic".into()],
        &mut quiet(),
    )
    .expect("trains");
    let dir = temp_dir("roundtrip");
    let path = dir.join("push.safetensors");
    model_file::save(&net, &path).expect("saves");
    let loaded = model_file::load(&path).expect("loads");
    let rows: Vec<usize> = (0..data.len()).collect();
    assert_eq!(
        net.predict_rows(&data, &rows).expect("in memory"),
        loaded.predict_rows(&data, &rows).expect("loaded"),
        "batch predictions"
    );
    for i in [0, 7, 199] {
        let input = data.input(i);
        let pts: Vec<[f64; 2]> = input.chunks(2).map(|c| [c[0], c[1]]).collect();
        let (cur, near) = pts.split_at(N);
        assert_eq!(
            net.predict_push(cur, near).expect("in memory"),
            loaded.predict_push(cur, near).expect("loaded")
        );
    }
    assert_eq!(loaded.training(), net.training());
    assert_eq!(loaded.dataset(), net.dataset());
    assert_eq!(net.dataset().sha256, data.sha256_hex());
    let _ = std::fs::remove_dir_all(&dir);
}

fn saved_model(dir: &Path) -> PathBuf {
    let data = synthetic(60, 4);
    let net = train(&data, &quick_config(5), None, &[], &mut quiet()).expect("trains");
    let path = dir.join("m.safetensors");
    model_file::save(&net, &path).expect("saves");
    path
}

fn edit_meta(path: &Path, edit: impl FnOnce(&mut ModelMeta)) {
    let text = std::fs::read_to_string(meta_path(path)).expect("meta");
    let mut meta: ModelMeta = serde_json::from_str(&text).expect("parses");
    edit(&mut meta);
    std::fs::write(
        meta_path(path),
        serde_json::to_string(&meta).expect("serialises"),
    )
    .expect("writes");
}

fn load_err(path: &Path) -> String {
    match model_file::load(path) {
        Ok(_) => panic!("{} loaded", path.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_model_files_are_refused_with_named_errors() {
    let dir = temp_dir("bad-models");

    let p = saved_model(&dir);
    edit_meta(&p, |m| m.format_version = 99);
    let e = load_err(&p);
    assert!(
        e.contains("format version 99") && e.contains("m.json"),
        "{e}"
    );

    let p = saved_model(&dir);
    edit_meta(&p, |m| m.layers[1] = 50);
    let e = load_err(&p);
    assert!(
        e.contains("layers.0.weight") && e.contains("[100, 40]"),
        "{e}"
    );

    let p = saved_model(&dir);
    edit_meta(&p, |m| m.contour_samples = 12);
    let e = load_err(&p);
    assert!(e.contains("N = 12"), "{e}");

    let p = saved_model(&dir);
    edit_meta(&p, |m| {
        m.input_normalisation.std.pop().map(|_| ()).unwrap_or(())
    });
    let e = load_err(&p);
    assert!(e.contains("input normalisation"), "{e}");

    let p = saved_model(&dir);
    edit_meta(&p, |m| m.layers = vec![40, 100_000, 4]);
    let e = load_err(&p);
    assert!(e.contains("width 100000"), "{e}");

    // Weights from another model beside this description.
    let p = saved_model(&dir);
    let other = synthetic(60, 5);
    let other = train(
        &other,
        &TrainConfig {
            seed: 9,
            ..quick_config(5)
        },
        None,
        &[],
        &mut quiet(),
    )
    .expect("trains");
    let q = dir.join("other.safetensors");
    model_file::save(&other, &q).expect("saves");
    std::fs::copy(&q, &p).expect("copies");
    let e = load_err(&p);
    assert!(e.contains("weights hash"), "{e}");

    let p = saved_model(&dir);
    let bytes = std::fs::read(&p).expect("reads");
    std::fs::write(&p, &bytes[..bytes.len() / 2]).expect("truncates");
    let e = load_err(&p);
    assert!(e.contains("not a safetensors file"), "{e}");

    let p = saved_model(&dir);
    std::fs::write(meta_path(&p), "{\"format\": 1").expect("writes");
    let e = load_err(&p);
    assert!(e.contains("not a model description"), "{e}");

    // A NaN weight (its hash matching, as a diverged training would save it) is refused at
    // load, not at the first push after the set-up.
    let p = saved_model(&dir);
    let mut tensors =
        candle_core::safetensors::load(&p, &candle_core::Device::Cpu).expect("tensors");
    let w = &tensors["layers.0.weight"];
    let nan = (w.ones_like().expect("ones") * f64::NAN).expect("nan");
    tensors.insert("layers.0.weight".into(), nan);
    candle_core::safetensors::save(&tensors, &p).expect("saves");
    let meta: ModelMeta =
        serde_json::from_str(&std::fs::read_to_string(meta_path(&p)).expect("meta"))
            .expect("parses");
    let layers = meta.layers;
    let mlp = sandservo_learn::network::Mlp::from_tensors(&layers, &tensors).expect("mlp");
    let hash = model_file::weights_sha256(&mlp).expect("hash");
    edit_meta(&p, |m| m.weights_sha256 = hash);
    let e = load_err(&p);
    assert!(
        e.contains("layers.0.weight") && e.contains("non-finite"),
        "{e}"
    );

    let e = load_err(&dir.join("missing.safetensors"));
    assert!(e.contains("missing.json"), "{e}");
    let e = load_err(&dir.join("model.bin"));
    assert!(e.contains("MODEL.safetensors"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_training_input_is_refused() {
    let mut s = Samples::new(N).expect("N > 0");
    let short = vec![[0.0, 0.0]; N - 1];
    let full = vec![[0.0, 0.0]; N];
    assert!(matches!(
        s.push(&short, &full, [0.0; 4]),
        Err(LearnError::Data(_))
    ));
    assert!(s.push(&full, &full, [f64::NAN, 0.0, 0.0, 0.0]).is_err());
    assert!(Samples::new(0).is_err());
    let tiny = synthetic(2, 6);
    let e = train(&tiny, &quick_config(5), None, &[], &mut quiet()).expect_err("2 examples");
    assert!(e.to_string().contains("at least 3"), "{e}");
    for bad in [
        TrainConfig {
            epochs: 0,
            ..quick_config(5)
        },
        TrainConfig {
            learning_rate: f64::NAN,
            ..quick_config(5)
        },
        TrainConfig {
            threads: 0,
            ..quick_config(5)
        },
    ] {
        assert!(matches!(bad.validate(), Err(LearnError::Config(_))));
    }
    let data = synthetic(50, 7);
    let net: PushNet = train(&data, &quick_config(3), None, &[], &mut quiet()).expect("trains");
    let e = net
        .predict_push(&short, &full)
        .expect_err("wrong contour length");
    assert!(e.to_string().contains("N = 10"), "{e}");
    // A stop request ends training with its own error.
    let e = train(&data, &quick_config(100), None, &[], &mut |p| {
        if p.epoch == 3 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .expect_err("stopped");
    assert!(matches!(e, LearnError::Interrupted { epochs: 3 }), "{e}");
}

#[test]
fn training_continues_from_a_model() {
    let data = synthetic(300, 8);
    let first = train(&data, &quick_config(100), None, &[], &mut quiet()).expect("trains");
    let more = train(&data, &quick_config(100), Some(&first), &[], &mut quiet()).expect("more");
    let (a, b) = (first.training().expect("a"), more.training().expect("b"));
    assert!(b.continued_from.is_some());
    assert!(
        b.best_val_loss < a.best_val_loss,
        "{} -> {}",
        a.best_val_loss,
        b.best_val_loss
    );
    assert_eq!(first.input_normaliser(), more.input_normaliser());
}
