//! Beats (placeholder replaced below).
