"""The perception node. Its core is the open issue 5; until then it says so and exits."""

from rearrange_common.unavailable import exit_not_available


def main() -> None:
    exit_not_available("perception node", 5)


if __name__ == "__main__":
    main()
