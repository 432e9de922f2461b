"""What every task's simulated operator shares: minimum-jerk submovements and Fitts' law
(`min_jerk`), the hand's skill and its tremor (`skill`). Each task owns its own operator."""
