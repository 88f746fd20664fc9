"""How fast amtc runs: the world, the game, collection, a TD3 update, and all of them in one suite."""
