//! The subcommands of `homeward-sim`, one module each.

pub mod battery;
pub mod demo;
pub mod drive;
pub mod drive_return;
pub mod explore;
pub mod linear;
pub mod robot;
pub mod simulate;
