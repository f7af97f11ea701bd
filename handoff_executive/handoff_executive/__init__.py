"""handoff_executive: the /execute_handoff action, the whole handoff executed over the graph."""
