//! the digital twin: physics, arena, sensors, camera, air, simulated dongles.
//!
//! (skeleton: filled in by its issue)
