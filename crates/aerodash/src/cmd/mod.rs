//! One module per subcommand.
pub mod act;
pub mod common;
pub mod curve;
pub mod eval;
pub mod export;
pub mod fly;
pub mod imitate;
pub mod inspect;
pub mod plan;
pub mod report;
pub mod sim;
pub mod train;
