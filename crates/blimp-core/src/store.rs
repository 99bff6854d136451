//! Flash parameter store (skeleton: filled in by its issue).
