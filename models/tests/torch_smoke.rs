//! libtorch is really linked and usable: Adam trains a small MLP; Jacobians with create_graph work.

use semmap_models::{batch_jacobian, seed, set_threads, ResMlp, ResMlpConfig};
use tch::{nn, nn::Module, nn::OptimizerConfig, Device, Kind, Tensor};

#[test]
fn adam_fits_a_small_mlp() {
    seed(7);
    set_threads(0);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = ResMlp::new(
        &vs.root(),
        ResMlpConfig {
            input: 2,
            output: 3,
            width: 32,
            blocks: 2,
            zero_last: false,
        },
    );
    let x = Tensor::rand([256, 2], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
    // Target: a smooth map square → R³ (a paraboloid patch).
    let target = Tensor::cat(
        &[x.copy(), (&x * &x).sum_dim_intlist(1, true, Kind::Float)],
        1,
    );
    let mut opt = nn::Adam::default().build(&vs, 1e-2).expect("adam");
    let loss0 = net
        .forward(&x)
        .mse_loss(&target, tch::Reduction::Mean)
        .double_value(&[]);
    for _ in 0..200 {
        let loss = net.forward(&x).mse_loss(&target, tch::Reduction::Mean);
        opt.backward_step(&loss);
    }
    let loss1 = net
        .forward(&x)
        .mse_loss(&target, tch::Reduction::Mean)
        .double_value(&[]);
    assert!(loss1 < 0.05 * loss0, "loss {loss0} -> {loss1}");
}

#[test]
fn jacobian_with_create_graph_matches_analytic_and_is_differentiable() {
    seed(1);
    // f(x, y) = (x², x·y, sin y): J = [[2x, 0], [y, x], [0, cos y]].
    let x = Tensor::from_slice(&[0.3f32, -0.7, 1.1, 0.4])
        .reshape([2, 2])
        .set_requires_grad(true);
    let a = x.narrow(1, 0, 1);
    let b = x.narrow(1, 1, 1);
    let y = Tensor::cat(&[&a * &a, &a * &b, b.sin()], 1);
    let j = batch_jacobian(&y, &x).expect("jacobian");
    assert_eq!(j.size(), [2, 3, 2]);
    let v = |s: i64, r: i64, c: i64| j.double_value(&[s, r, c]);
    let (x0, y0) = (0.3f64, -0.7f64);
    assert!((v(0, 0, 0) - 2.0 * x0).abs() < 1e-6);
    assert!((v(0, 1, 0) - y0).abs() < 1e-6);
    assert!((v(0, 1, 1) - x0).abs() < 1e-6);
    assert!((v(0, 2, 1) - y0.cos()).abs() < 1e-6);
    assert!(v(0, 0, 1).abs() < 1e-9);
    // Second order: d/dx of Σ J = d/dx (2x + y + x + cos y) = (3, 1 - sin y).
    let g = Tensor::run_backward(&[j.sum(Kind::Float)], &[&x], false, false);
    let g = &g[0];
    assert!((g.double_value(&[0, 0]) - 3.0).abs() < 1e-5);
    assert!((g.double_value(&[0, 1]) - (1.0 - y0.sin())).abs() < 1e-5);
}

#[test]
fn zero_last_layer_starts_at_zero() {
    let vs = nn::VarStore::new(Device::Cpu);
    let net = ResMlp::new(
        &vs.root(),
        ResMlpConfig {
            input: 2,
            output: 2,
            width: 16,
            blocks: 1,
            zero_last: true,
        },
    );
    let x = Tensor::rand([8, 2], (Kind::Float, Device::Cpu));
    assert_eq!(net.forward(&x).abs().max().double_value(&[]), 0.0);
}
