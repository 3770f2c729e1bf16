//! PPO's hand-written minibatch loss and gradient (backbones/ppo_loss.rs) and Wocar-PPO's
//! regulariser against burn's autodiff of the same expressions — the form PPO's update had while
//! it learned on burn — on minibatches where every branch is taken: ratios inside and outside the
//! clip range with advantages of both signs, values inside and outside the value clip range.
use burn::module::Param;
use burn::tensor::{Tensor, TensorData};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
mod support;
use serl_algos::backbones::ppo::ActorCritic;
use serl_algos::backbones::ppo_loss::{
    LN_2PI, LossBatch, LossCoefficients, LossTapes, loss_and_gradients,
};
use serl_algos::backbones::wocar_ppo::regulariser;
use serl_algos::nn::{Activation, Dense, Mlp, MlpConfig, clip_grad_norm, device};
use support::close;

fn t2(v: &[f32], r: usize, c: usize) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), [r, c]), &device().autodiff())
}

fn vec1(t: Tensor<1>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

/// Per parameter tensor of `net` (weight, bias per layer) its gradient in `grads`.
fn mlp_grads(net: &Mlp, grads: &burn::tensor::Gradients) -> Vec<Vec<f32>> {
    let v = |t: Tensor<2>| t.into_data().try_to_vec::<f32>().unwrap();
    net.layers
        .iter()
        .flat_map(|l| {
            let gw = v(l.weight.grad(grads).unwrap());
            let gb = vec1(l.bias.as_ref().unwrap().grad(grads).unwrap());
            [gw, gb]
        })
        .collect()
}

struct Case {
    model: ActorCritic,
    obs: Vec<f32>,
    act: Vec<f32>,
    old_logp: Vec<f32>,
    adv: Vec<f32>,
    ret: Vec<f32>,
    old_v: Vec<f32>,
}

const B: usize = 48;
const OD: usize = 7;
const AD: usize = 3;

fn case(rng: &mut StdRng) -> Case {
    let dev = device();
    let actor = MlpConfig::new(vec![OD, 16, 16, AD], Activation::Tanh).init(&dev, rng);
    let critic = MlpConfig::new(vec![OD, 16, 16, 1], Activation::Tanh).init(&dev, rng);
    let model = ActorCritic {
        actor: Dense::from_mlp(&actor),
        critic: Dense::from_mlp(&critic),
        log_std: (0..AD).map(|_| rng.random_range(-0.7f32..0.3)).collect(),
    };
    let obs: Vec<f32> = (0..B * OD).map(|_| rng.random_range(-2f32..2.0)).collect();
    let mu = model.actor.forward(&obs, B);
    let v = model.critic.forward(&obs, B);
    let mut act = Vec::new();
    let mut old_logp = Vec::new();
    for i in 0..B {
        let mut lp = 0.0;
        for j in 0..AD {
            let s = model.log_std[j].exp();
            let a = mu[i * AD + j] + s * rng.random_range(-2f32..2.0);
            let z = (a - mu[i * AD + j]) / s;
            lp += -0.5 * z * z - model.log_std[j] - 0.5 * LN_2PI;
            act.push(a);
        }
        // log ratios in ±0.5: r from 0.61 to 1.65, so both sides of the clip range [0.8, 1.2].
        old_logp.push(lp + rng.random_range(-0.5f32..0.5));
    }
    let adv = (0..B).map(|_| rng.random_range(-2f32..2.0)).collect();
    // V − V_old in ±0.6 (clip 0.2), returns around V.
    let old_v: Vec<f32> = v
        .iter()
        .map(|x| x + rng.random_range(-0.6f32..0.6))
        .collect();
    let ret = v.iter().map(|x| x + rng.random_range(-1f32..1.0)).collect();
    Case {
        model,
        obs,
        act,
        old_logp,
        adv,
        ret,
        old_v,
    }
}

/// burn's loss (CleanRL's expression, as PPO's update formed it on burn) and its gradients: per
/// parameter tensor in [`ActorCritic::params`]'s order.
fn burn_loss(c: &Case, k: &LossCoefficients) -> (f32, [f32; 5], Vec<Vec<f32>>) {
    let dev = device().autodiff();
    let to_mlp = |d: &Dense| d.to_mlp(&dev);
    let (actor, critic) = (to_mlp(&c.model.actor), to_mlp(&c.model.critic));
    let ls = Param::from_tensor(Tensor::<1>::from_data(
        TensorData::new(c.model.log_std.clone(), [AD]),
        &dev,
    ));
    let o = t2(&c.obs, B, OD);
    let (a, old_lp) = (t2(&c.act, B, AD), t2(&c.old_logp, B, 1));
    let (adv, ret, old_v) = (t2(&c.adv, B, 1), t2(&c.ret, B, 1), t2(&c.old_v, B, 1));
    let mean = actor.forward(o.clone());
    let log_std = ls.val().unsqueeze::<2>();
    let z = (a - mean) / log_std.clone().exp();
    let new_lp = (z.clone() * z * (-0.5) - log_std.clone() - 0.5 * LN_2PI).sum_dim(1);
    let log_ratio = new_lp - old_lp;
    let ratio = log_ratio.clone().exp();
    let pg1 = -adv.clone() * ratio.clone();
    let pg2 = -adv * ratio.clone().clamp(1.0 - k.clip_coef, 1.0 + k.clip_coef);
    let pg_loss = pg1.max_pair(pg2).mean();
    let v = critic.forward(o);
    let v_loss = if k.clip_vloss {
        let unclipped = (v.clone() - ret.clone()).powi_scalar(2);
        let vc = old_v.clone() + (v - old_v).clamp(-k.clip_coef, k.clip_coef);
        unclipped.max_pair((vc - ret).powi_scalar(2)).mean() * 0.5
    } else {
        (v - ret).powi_scalar(2).mean() * 0.5
    };
    let entropy = (log_std + 0.5 + 0.5 * LN_2PI).sum();
    let loss = pg_loss.clone() - entropy.clone() * k.ent_coef + v_loss.clone() * k.vf_coef;
    let approx_kl = ((ratio.clone() - 1.0) - log_ratio).mean();
    let clipfrac = (ratio - 1.0).abs().greater_elem(k.clip_coef).float().mean();
    let scalar = |t: Tensor<1>| t.into_scalar::<f32>();
    let terms = [
        scalar(v_loss),
        scalar(pg_loss),
        scalar(entropy),
        scalar(approx_kl),
        scalar(clipfrac),
    ];
    let total = scalar(loss.clone());
    let grads = loss.backward();
    let mut g = mlp_grads(&actor, &grads);
    g.extend(mlp_grads(&critic, &grads));
    g.push(vec1(ls.grad(&grads).unwrap()));
    (total, terms, g)
}

#[test]
fn loss_and_gradients_equal_burns_autodiff() {
    let mut rng = StdRng::seed_from_u64(11);
    for (clip_vloss, ent_coef) in [(true, 0.0), (true, 0.01), (false, 1e-4)] {
        let k = LossCoefficients {
            clip_coef: 0.2,
            clip_vloss,
            ent_coef,
            vf_coef: 0.5,
        };
        let c = case(&mut rng);
        let batch = LossBatch {
            obs: &c.obs,
            actions: &c.act,
            old_logp: &c.old_logp,
            advantages: &c.adv,
            returns: &c.ret,
            old_values: &c.old_v,
        };
        let mut grads = c.model.zeros_like();
        let mut tapes = LossTapes::default();
        let t = loss_and_gradients(&c.model, &batch, &k, &mut tapes, &mut grads);
        let (total, terms, want) = burn_loss(&c, &k);
        let got = [
            t.value_loss,
            t.policy_loss,
            t.entropy,
            t.approx_kl,
            t.clipfrac,
        ];
        close(&got, &terms, 1e-5, "terms");
        close(&[t.total(&k)], &[total], 1e-5, "loss");
        // Every branch taken: some ratios clipped, some not.
        assert!(
            t.clipfrac > 0.2 && t.clipfrac < 0.9,
            "clipfrac {}",
            t.clipfrac
        );
        for (n, (g, w)) in grads.params().zip(&want).enumerate() {
            close(g, w, 1e-4, &format!("gradient tensor {n}"));
        }
        close(
            tapes.actor.output(),
            &c.model.actor.forward(&c.obs, B),
            1e-6,
            "μ",
        );
    }
}

#[test]
fn wocar_regulariser_gradient_equals_burns_autodiff() {
    let mut rng = StdRng::seed_from_u64(5);
    let c = case(&mut rng);
    let adv_obs: Vec<f32> = c
        .obs
        .iter()
        .map(|x| x + rng.random_range(-0.1f32..0.1))
        .collect();
    let mean = c.model.actor.forward(&c.obs, B);
    let mut grads = c.model.actor.zeros_like();
    let weight = 0.3;
    let value = regulariser(
        &c.model.actor,
        &mean,
        &adv_obs,
        &c.model.log_std,
        weight,
        &mut grads,
    );
    // burn: mean_i Σ_j ((μ(ŝ) − μ(s)) / σ)², μ(s) detached.
    let dev = device().autodiff();
    let actor = c.model.actor.to_mlp(&dev);
    let inv_var: Vec<f32> = c.model.log_std.iter().map(|l| (-2.0 * l).exp()).collect();
    let mu0 = actor.forward(t2(&c.obs, B, OD)).detach();
    let diff = actor.forward(t2(&adv_obs, B, OD)) - mu0;
    let reg = (diff.powi_scalar(2) * t2(&inv_var, 1, AD))
        .sum_dim(1)
        .mean();
    let want_value = reg.clone().into_scalar::<f32>();
    let g = (reg * weight).backward();
    close(&[value], &[want_value], 1e-5, "regulariser");
    for (n, (got, want)) in grads.params().zip(mlp_grads(&actor, &g)).enumerate() {
        close(got, &want, 1e-4, &format!("gradient tensor {n}"));
    }
}

#[test]
fn gradient_clipping_is_joint_over_all_tensors() {
    // ‖(3, 4, 12)‖ = 13: scaled by 0.5 / (13 + 1e-6) together, not tensor by tensor.
    let mut g = [vec![3.0f32, 4.0], vec![12.0]];
    let norm = clip_grad_norm(g.iter_mut(), 0.5);
    assert!((norm - 13.0).abs() < 1e-5);
    let s = 0.5 / (13.0 + 1e-6);
    close(&g[0], &[3.0 * s, 4.0 * s], 1e-6, "first");
    close(&g[1], &[12.0 * s], 1e-6, "second");
    // Below the bound nothing changes.
    let mut h = [vec![0.1f32, 0.2]];
    clip_grad_norm(h.iter_mut(), 0.5);
    assert_eq!(h[0], vec![0.1, 0.2]);
}
