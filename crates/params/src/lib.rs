//! mochi's parameter table: one declaration for firmware store, station validation and docs.
//!
//! (skeleton: filled in by its issue)
#![cfg_attr(not(feature = "std"), no_std)]
