"""The measuring commands' libraries: bench and its peers (Embree,
Mitsuba 3), profile, tradeoff and its plot, and info."""
