"""Spring-damper formation control: the virtual-force model of the formation (also the localization motion model), leader and follower controllers."""
