"""How well and how fast a student learns: against SB3 TD3 + HER, reference policies, reachable goals, the car."""
