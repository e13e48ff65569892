"""
Offline tools, ROS-free, never run on the robot: datasets, training, metrics, bags.

Dataset CSVs (``datasets``, ``samples``), forest training and scikit-learn conversion
(``training``, ``sklearn_forest``, ``size_study``), accuracy (``metrics``), rosbag2
files (``bagio``, ``bag_recording``, ``bag_evaluation``), estimator measurements
(``estimator_bench``) and the processes of a simulated follower (``stack``).
"""
