//! The one fact the plant and the agents share about a battery's dynamics.

/// One tick of eq. (1), `dE_i/dt = −P_i/T`, with the power held over the tick:
/// `E − dt·P/T`, clamped to [0, 1]. The plant integrates with it, and a certified
/// agent predicts its next SoC with it, so the prediction is exact bit for bit.
pub fn soc_step(soc: f64, power: f64, dt: f64, time_scale: f64) -> f64 {
    let next = soc - dt * power / time_scale;
    if next < 0.0 {
        0.0
    } else {
        next.min(1.0)
    }
}
