//! bess-run: what every process of a run shares besides the bus. The bus
//! (`bess-bus`) is how the processes talk; this is how each of them lives:
//!
//! - [`process`]: exit codes and their meanings ([`exit`], [`fail`], [`code_of`]),
//!   the run's mode and overrun policy, the flags that name a run to each
//!   process ([`RunArgs`]), clocks, real-time controls and every libc call;
//! - [`run_dir`]: the files of a run's output folder and how they are written;
//! - [`owner`] and [`reclaim`]: who owns a run's id and folder, and what a dead
//!   run left behind;
//! - [`timing`]: the plant's timing summaries, from its ticks.

pub mod owner;
pub mod process;
pub mod reclaim;
pub mod run_dir;
pub mod timing;

pub use owner::own_run_id;
pub use process::sys::{die_with_parent, monotonic_ns};
pub use process::{code_of, exit, fail, Exit, Mode, OverrunPolicy, RunArgs};
