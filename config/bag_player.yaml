bag_player:
  ros__parameters:
    bag: ""
    topics: [""]                 # [""] = every topic
    pacing: recorded             # recorded | fast
    rate: 1.0
    wait_for_subscribers_s: 2.0
    loop: false
