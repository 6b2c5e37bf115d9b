//! bess-hil recorder: subscribes to every service of a run and writes all traffic to
//! MCAP. Not built yet; this crate reserves its place in the workspace layering
//! (config → agent, plant → recorder → CLI).
