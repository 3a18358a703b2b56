"""Side sinks for people: the Rerun live view (the only module importing rerun) and reports."""
