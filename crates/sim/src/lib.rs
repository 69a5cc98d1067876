//! Closed-loop simulation (to be built in issue 4).
