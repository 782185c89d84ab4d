"""``python -m sb3_maddpg.zoo <command> ...``: the same as the ``sb3-maddpg`` console script."""

# The guard matters: SubprocVecEnv's forkserver workers import the main module.
if __name__ == "__main__":
    from sb3_maddpg.zoo.cli import main

    main()
