"""Device interfaces and drivers (no Qt). Drivers are blocking; threading lives in ``cell/``."""
