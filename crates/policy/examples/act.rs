//! Loads an exported deployment file and computes the command for one world-frame observation and
//! goal heading.
//!
//! ```text
//! aerodash export --policy policies/s2s --format safetensors --out policy.safetensors
//! cargo run --release -p policy --example act -- policy.safetensors
//! ```
//! The vehicle hovers 5 m above and 3 m east of the goal, level, at rest, facing east (heading 0,
//! index 18), and the goal heading is 0.7 rad; the example then feeds the normalised action back
//! into `prev_action` (indices 19..23) as a flight loop must. The goal is the last waypoint, so the
//! next-waypoint block (23..26) and `has_next` (26) are 0. The observation is in the world frame
//! (ENU, z up); `act` turns it into the goal frame the network takes.
use aerodash_policy::{Policy, ACT_DIM, OBS_DIM};

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: act POLICY.safetensors");
        std::process::exit(2);
    };
    let bytes = std::fs::read(&path).unwrap_or_else(|e| {
        eprintln!("cannot read {path}: {e}");
        std::process::exit(1);
    });
    let mut policy = Policy::from_bytes(&bytes).unwrap_or_else(|e| {
        eprintln!("{path}: {e}");
        std::process::exit(1);
    });
    println!(
        "policy {:?} ({:?}), vehicle {}",
        policy.sizes(),
        policy.activation(),
        policy.metadata("aerodash.vehicle").unwrap_or("?")
    );
    let mut obs = [0.0f32; OBS_DIM];
    let goal_yaw_rad = 0.7f32;
    // Rotation matrix body→world = identity (row-major at 3..12), so the heading at 18 is 0.
    obs[3] = 1.0;
    obs[7] = 1.0;
    obs[11] = 1.0;
    // Position relative to the goal, p − p_goal (world, m) at 12..15.
    obs[12] = 3.0;
    obs[14] = 5.0;
    // No waypoint after this goal: obs[23..27] (next − goal, has_next) stay 0.
    let (mut action, mut normalised) = ([0.0f32; ACT_DIM], [0.0f32; ACT_DIM]);
    for step in 0..3 {
        if let Err(e) = policy.act_full(&obs, goal_yaw_rad, &mut action, &mut normalised) {
            eprintln!("act: {e}");
            std::process::exit(1);
        }
        println!(
            "step {step}: thrust {:.4} m/s², body rates [{:.4}, {:.4}, {:.4}] rad/s (normalised {normalised:?})",
            action[0], action[1], action[2], action[3]
        );
        obs[19..23].copy_from_slice(&normalised); // prev_action of the next observation
    }
}
