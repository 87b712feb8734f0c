//! The inference role (the paper's reasoner): batches observations from all actors
//! dynamically, runs the current actor network, and swaps weights by version
//! without dropping or stalling requests.
