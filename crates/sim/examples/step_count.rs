//! Instruction-count harness for the inner step: `valgrind --tool=callgrind
//! --toggle-collect='*run_steps*' target/release/examples/step_count [n_steps]` counts only the
//! stepping (not setup), so `Ir / (500 · n_steps)` is instructions per vehicle-step, immune to
//! machine load. The batch mirrors `aerodash bench sim` (randomised a300, gentle CTBR commands).
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use sim::{Batch, Ctbr, Quadrotor, Randomization, SimConfig, State};

const N: usize = 500;

#[inline(never)]
fn run_steps(b: &mut Batch, cmds: &[Ctbr], n: usize, status: &mut [Result<(), sim::SimError>], single: bool) {
    if single {
        for (q, c) in b.vehicles.iter_mut().zip(cmds) {
            q.step_ctbr_n(c, n, 0.001).unwrap();
        }
    } else {
        b.step_ctbr(cmds, n, 0.001, status).unwrap();
    }
}

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(10);
    // `single` as the second argument: `Quadrotor::step_ctbr_n` one vehicle at a time.
    let single = std::env::args().nth(2).is_some_and(|a| a == "single");
    let cfg = SimConfig::default();
    let nom = cfg.resolve_vehicle().unwrap();
    let r = Randomization { drag_rel: 0.2, motor_time_constant_rel: 0.2, ..Randomization::default() };
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let mut vehicles = Vec::with_capacity(N);
    let mut cmds = Vec::with_capacity(N);
    for i in 0..N {
        let p = r.sample(&nom, &mut rng);
        let mut q = Quadrotor::new(nom, cfg.rate_controller, State::hover_at([0.0; 3], &nom));
        q.reset(State::hover_at([0.0, 0.0, 10.0], &p), p);
        vehicles.push(q);
        let k = i as f64;
        cmds.push(Ctbr {
            thrust_mps2: nom.gravity_mps2 * (1.0 + 0.1 * (k * 0.37).sin()),
            rates_body_rad_s: [0.2 * (k * 0.1).sin(), 0.2 * (k * 0.2).cos(), 0.1 * (k * 0.3).sin()],
        });
    }
    let mut b = Batch::new(vehicles);
    let mut status = vec![Ok(()); N];
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| run_steps(&mut b, &cmds, n, &mut status, single));
    // A checksum of the final states so the work cannot be optimised away, and to compare runs.
    let mut h: u64 = 0;
    for q in &b.vehicles {
        let s = q.state;
        for v in s
            .pos_world
            .iter()
            .chain(&s.quat_body_to_world)
            .chain(&s.vel_world)
            .chain(&s.omega_body)
            .chain(&s.motor_speed_rad_s)
        {
            h = h.rotate_left(5) ^ v.to_bits();
        }
    }
    println!("{n} steps x {N} vehicles, state hash {h:016x}");
}
