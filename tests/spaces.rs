//! Spaces: `contains`, seeded `sample`, Gymnasium's sampling rules (property tests).
use proptest::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;
use serl_envs::{Action, BoxSpace, DType, Discrete, Space};

proptest! {
    #[test]
    fn bounded_box_samples_lie_in_the_box(seed in any::<u64>(), lo in -10.0f64..0.0, width in 0.0f64..20.0, n in 1usize..12) {
        let b = BoxSpace::uniform(lo, lo + width, vec![n], DType::F64);
        let mut rng = StdRng::seed_from_u64(seed);
        for _ in 0..20 {
            let x = b.sample(&mut rng);
            prop_assert!(b.contains(&x), "{x:?} not in [{lo}, {}]", lo + width);
        }
    }

    #[test]
    fn same_seed_same_samples(seed in any::<u64>()) {
        let b = BoxSpace::uniform(-1.0, 1.0, vec![6], DType::F32);
        let a1 = b.sample(&mut StdRng::seed_from_u64(seed));
        let a2 = b.sample(&mut StdRng::seed_from_u64(seed));
        prop_assert_eq!(a1, a2);
    }

    #[test]
    fn discrete_samples_lie_in_range(seed in any::<u64>(), n in 1usize..50) {
        let d = Discrete { n };
        let mut rng = StdRng::seed_from_u64(seed);
        for _ in 0..20 {
            prop_assert!(d.contains(d.sample(&mut rng)));
        }
    }
}

#[test]
fn contains_checks_length_and_bounds() {
    let b = BoxSpace::new(vec![-1.0, 0.0], vec![1.0, 2.0], vec![2], DType::F64);
    assert!(b.contains(&[0.0, 2.0]));
    assert!(!b.contains(&[0.0, 2.1]));
    assert!(!b.contains(&[-1.5, 1.0]));
    assert!(!b.contains(&[0.0]));
    assert!(!b.contains(&[f64::NAN, 1.0]));
}

#[test]
fn unbounded_and_half_bounded_dims_are_sampled_as_gymnasium_does() {
    let b = BoxSpace::new(
        vec![f64::NEG_INFINITY, 3.0, f64::NEG_INFINITY],
        vec![f64::INFINITY, f64::INFINITY, -3.0],
        vec![3],
        DType::F64,
    );
    let mut rng = StdRng::seed_from_u64(0);
    let xs: Vec<Vec<f64>> = (0..4000).map(|_| b.sample(&mut rng)).collect();
    let mean = |i: usize| xs.iter().map(|x| x[i]).sum::<f64>() / xs.len() as f64;
    assert!(mean(0).abs() < 0.08, "normal mean {}", mean(0));
    assert!((mean(1) - 4.0).abs() < 0.08, "3 + Exp(1) mean {}", mean(1));
    assert!((mean(2) + 4.0).abs() < 0.08, "-3 - Exp(1) mean {}", mean(2));
    assert!(xs.iter().all(|x| x[1] >= 3.0 && x[2] <= -3.0));
}

#[test]
fn float32_boxes_sample_float32_values_and_actions_validate() {
    let s = Space::Box(BoxSpace::uniform(-1.0, 1.0, vec![3], DType::F32));
    let mut rng = StdRng::seed_from_u64(1);
    let Action::Continuous(a) = s.sample_action(&mut rng) else {
        panic!()
    };
    assert_eq!(a.len(), 3);
    assert!(Action::Continuous(a).validate(&s).is_ok());
    let d = Space::Discrete(Discrete { n: 4 });
    assert!(Action::Discrete(3).validate(&d).is_ok());
    assert!(Action::Discrete(4).validate(&d).is_err());
    assert_eq!(d.to_string(), "Discrete(4)");
    assert_eq!(s.to_string(), "Box(-1, 1, [3], F32)");
}
