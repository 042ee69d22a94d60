//! From a resolved config to the training environment.

use crate::{Config, SetupError};

/// The environment `cfg.train.env` names, with `cfg.ppo.num_envs` copies.
///
/// For the quadrotor, the environments' random streams derive from both `task.seed` and
/// `ppo.seed`, so `--set ppo.seed=N` alone gives an independent run.
pub fn build_env(cfg: &Config) -> Result<Box<dyn ppo::VecEnv>, SetupError> {
    match cfg.train.env.as_str() {
        "pointmass" => Ok(Box::new(
            ppo::envs::PointMassEnv::new(cfg.ppo.pointmass.clone(), cfg.ppo.num_envs, cfg.ppo.seed)
                .map_err(SetupError::Ppo)?,
        )),
        "quadrotor" => {
            let mut task_cfg = cfg.task.clone();
            task_cfg.seed ^= cfg.ppo.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15);
            pmm::Limits::from_config(&cfg.pmm).validate().map_err(SetupError::Pmm)?;
            Ok(Box::new(task::QuadEnv::new(cfg.ppo.num_envs, &task_cfg, &cfg.sim, &cfg.pmm).map_err(SetupError::Task)?))
        }
        other => Err(SetupError::UnknownEnv(other.to_string())),
    }
}

/// The metadata every policy file of a training run carries: for the quadrotor, the
/// [`task::BundleSpec`] of the run's task and simulator (what the network's inputs and outputs
/// mean, so that the file describes itself); nothing for the point-mass test environment.
pub fn policy_metadata(cfg: &Config) -> Result<Vec<(String, String)>, SetupError> {
    match cfg.train.env.as_str() {
        "quadrotor" => {
            Ok(vec![task::BundleSpec::for_training(&cfg.task, &cfg.sim).map_err(SetupError::Task)?.metadata()])
        }
        _ => Ok(Vec::new()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builds_each_environment_and_names_an_unknown_one() {
        let mut cfg = Config::default();
        cfg.ppo.num_envs = 3;
        assert_eq!(build_env(&cfg).unwrap().num_envs(), 3);
        cfg.train.env = "quadrotor".into();
        let env = build_env(&cfg).unwrap();
        assert_eq!((env.num_envs(), env.obs_dim(), env.act_dim()), (3, task::OBS_DIM, task::ACT_DIM));
        cfg.train.env = "boat".into();
        let e = build_env(&cfg).err().unwrap().to_string();
        assert!(e.contains("train.env") && e.contains("boat"), "{e}");
    }
}
