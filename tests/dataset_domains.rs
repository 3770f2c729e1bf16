//! D_n holds both domains the Agent interface speaks: vector rows and u8 image frames, continuous
//! actions and discrete ones (one value per row). A pixel-game dataset with discrete actions
//! round-trips through `.npz` unchanged, so pixel methods and DQN-family π_0 need no new format.
use serl_evolutions::dataset::{Column, Dataset, FORMAT, Meta};
use serl_evolutions::layout::{ImageLayout, Layout};

fn pixel_dataset() -> Dataset {
    let (old, new) = (
        ImageLayout::new(6, 4, 1, (2, 2)),
        ImageLayout::new(6, 4, 3, (2, 2)),
    );
    let rows = 5;
    let frame = |w: usize, k: usize| {
        (0..w)
            .map(|i| ((i * 7 + k * 13) % 256) as u8)
            .collect::<Vec<u8>>()
    };
    let col =
        |w: usize, shift: usize| Column::U8((0..rows).flat_map(|k| frame(w, k + shift)).collect());
    Dataset {
        meta: Meta {
            format: FORMAT.into(),
            env: "Pong".into(),
            schedule: "pixel-test".into(),
            schedule_seed: 3,
            stage: 1,
            layout: Layout::Image(old.clone()),
            next_layout: Layout::Image(new.clone()),
            action_dim: 1,
        },
        obs: col(24, 0),
        obs_next_stage: col(72, 0),
        next_obs: col(24, 1),
        next_obs_next_stage: col(72, 1),
        // Discrete actions 0..6, stored as one value per row.
        actions: vec![0.0, 3.0, 5.0, 1.0, 2.0],
        rewards: vec![0.0, 1.0, -1.0, 0.0, 1.0],
        terminated: vec![false, false, false, false, true],
        truncated: vec![false; rows],
        episode_returns: vec![-1.0, 2.0],
        episode_lengths: vec![3, 2],
    }
}

#[test]
fn image_frames_and_discrete_actions_round_trip() {
    let d = pixel_dataset();
    let path = std::env::temp_dir().join(format!("serl-pixel-dataset-{}.npz", std::process::id()));
    d.save(&path).unwrap();
    let back = Dataset::load(&path).unwrap();
    assert_eq!(back, d);
    assert!(matches!(back.obs, Column::U8(ref v) if v.len() == 5 * 24));
    assert_eq!(back.actions[1] as usize, 3);
    let _ = std::fs::remove_file(path);
}
