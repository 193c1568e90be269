//! Paper B's ankle robot (CARR) in closed loop (in progress).
