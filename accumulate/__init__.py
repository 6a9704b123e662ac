"""Method side: ego-motion estimators, dynamic correction, accumulation, metrics, detection."""
