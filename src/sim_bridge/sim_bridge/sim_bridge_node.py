"""The sim_bridge node: open issue 3; until then it says so and exits."""

from rearrange_common.unavailable import exit_not_available


def main() -> None:
    exit_not_available("sim_bridge node", 3)


if __name__ == "__main__":
    main()
