//! One module per subcommand.
pub mod common;
pub mod eval;
pub mod fly;
pub mod plan;
pub mod sim;
pub mod train;
