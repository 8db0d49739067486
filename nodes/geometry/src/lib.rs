//! Geometry algorithms of the method: Umeyama, deduplication, view selection, ICP, sampling.
