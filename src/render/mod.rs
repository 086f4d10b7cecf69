//! Rasterisation: ego-centric birdviews for the model, colour views for people.
pub mod tiles;
