//! on-camera perception: colour-family balloon detector, goal detector, colour training.
//!
//! (skeleton: filled in by its issue)
#![cfg_attr(not(feature = "std"), no_std)]
