//! Tracking controller with prescribed performance (to be built in issue 4).
