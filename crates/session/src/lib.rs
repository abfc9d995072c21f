//! Rating-session logic for lacelab, with no GUI types.
