# LIBERO-Plus language factor: hand-written, reviewed rewrites of every task instruction.
# Keys: suite -> the paper's instruction text (task ids map by this text, as everywhere).
# Three kinds, ordered by how far they move from the original wording:
#   synonym     the same sentence with words swapped for synonyms
#   paraphrase  the same request in a different sentence structure
#   context     the request with added, task-irrelevant context around it
# Review rule: every rewrite asks for exactly the original goal (same objects, same
# spatial references, same target), names no object that is not in the scene as a
# target, and contains no variant id or other bookkeeping.
spatial:
  pick up the black bowl between the plate and the ramekin and place it on the plate:
    synonym:
      - grab the black bowl between the plate and the ramekin and put it on the plate
      - pick up the dark bowl located between the dish and the ramekin and set it on the dish
    paraphrase:
      - take the black bowl that sits between the plate and the ramekin, then put it onto the plate
      - the black bowl between the plate and the ramekin should end up on the plate
    context:
      - the table needs tidying; first, pick up the black bowl between the plate and the ramekin and place it on the plate
      - without touching anything else, move the black bowl that lies between the plate and the ramekin onto the plate
  pick up the black bowl from table center and place it on the plate:
    synonym:
      - grab the black bowl from the middle of the table and put it on the plate
      - lift the dark bowl from the table center and set it on the dish
    paraphrase:
      - take the black bowl in the center of the table and put it onto the plate
      - the black bowl in the middle of the table goes on the plate
    context:
      - dinner is almost ready, so pick up the black bowl from the table center and place it on the plate
      - please clear the center of the table by moving the black bowl there onto the plate
  pick up the black bowl in the top drawer of the wooden cabinet and place it on the plate:
    synonym:
      - grab the black bowl in the upper drawer of the wooden cabinet and put it on the plate
      - take out the dark bowl from the top drawer of the wooden cupboard and set it on the dish
    paraphrase:
      - get the black bowl out of the wooden cabinet's top drawer and put it onto the plate
      - the black bowl inside the top drawer of the wooden cabinet should be placed on the plate
    context:
      - someone left a bowl in the cabinet; pick up the black bowl in the top drawer of the wooden cabinet and place it on the plate
      - we need the bowl for serving, so take the black bowl from the top drawer of the wooden cabinet and place it on the plate
  pick up the black bowl next to the cookie box and place it on the plate:
    synonym:
      - grab the black bowl beside the cookie box and put it on the plate
      - pick up the dark bowl next to the box of cookies and set it on the dish
    paraphrase:
      - take the black bowl that is beside the cookie box and move it onto the plate
      - the black bowl next to the cookie box belongs on the plate
    context:
      - leave the cookies where they are and just pick up the black bowl next to the cookie box and place it on the plate
      - the plate is waiting for a bowl; use the black bowl next to the cookie box and place it on the plate
  pick up the black bowl next to the plate and place it on the plate:
    synonym:
      - grab the black bowl beside the plate and put it on the plate
      - pick up the dark bowl next to the dish and set it on that dish
    paraphrase:
      - take the black bowl sitting beside the plate and put it onto the plate
      - the black bowl next to the plate should be moved onto the plate
    context:
      - the bowl is almost where it should be; pick up the black bowl next to the plate and place it on the plate
      - to set the table, lift the black bowl that is next to the plate and place it on the plate
  pick up the black bowl next to the ramekin and place it on the plate:
    synonym:
      - grab the black bowl beside the ramekin and put it on the plate
      - pick up the dark bowl next to the small ramekin and set it on the dish
    paraphrase:
      - take the black bowl that is beside the ramekin and move it onto the plate
      - the black bowl next to the ramekin goes on the plate
    context:
      - the ramekin stays put; just pick up the black bowl next to the ramekin and place it on the plate
      - when you are ready, lift the black bowl that sits next to the ramekin and place it on the plate
  pick up the black bowl on the cookie box and place it on the plate:
    synonym:
      - grab the black bowl on top of the cookie box and put it on the plate
      - lift the dark bowl resting on the box of cookies and set it on the dish
    paraphrase:
      - take the black bowl off the cookie box and put it onto the plate
      - the black bowl sitting on the cookie box should be moved onto the plate
    context:
      - the cookie box is not a shelf; pick up the black bowl on the cookie box and place it on the plate
      - carefully take the black bowl that is on the cookie box and place it on the plate, leaving the box where it is
  pick up the black bowl on the ramekin and place it on the plate:
    synonym:
      - grab the black bowl on top of the ramekin and put it on the plate
      - lift the dark bowl resting on the ramekin and set it on the dish
    paraphrase:
      - take the black bowl off the ramekin and put it onto the plate
      - the black bowl sitting on the ramekin should go on the plate
    context:
      - that bowl is balanced on the ramekin; pick up the black bowl on the ramekin and place it on the plate
      - to free the ramekin, lift the black bowl that is on it and place it on the plate
  pick up the black bowl on the stove and place it on the plate:
    synonym:
      - grab the black bowl on the stove and put it on the plate
      - lift the dark bowl from the cooktop and set it on the dish
    paraphrase:
      - take the black bowl off the stove and put it onto the plate
      - the black bowl that is on the stove should be moved onto the plate
    context:
      - the stove is needed for cooking; pick up the black bowl on the stove and place it on the plate
      - before anyone turns the stove on, take the black bowl on the stove and place it on the plate
  pick up the black bowl on the wooden cabinet and place it on the plate:
    synonym:
      - grab the black bowl on top of the wooden cabinet and put it on the plate
      - lift the dark bowl from the top of the wooden cupboard and set it on the dish
    paraphrase:
      - take the black bowl off the wooden cabinet and put it onto the plate
      - the black bowl sitting on the wooden cabinet should go on the plate
    context:
      - the bowl was stored up high; pick up the black bowl on the wooden cabinet and place it on the plate
      - to serve the meal, take the black bowl that is on top of the wooden cabinet and place it on the plate
object:
  pick up the alphabet soup and place it in the basket:
    synonym:
      - grab the alphabet soup and put it in the basket
      - pick up the can of alphabet soup and drop it into the basket
    paraphrase:
      - take the alphabet soup and put it inside the basket
      - the alphabet soup should end up in the basket
    context:
      - we are packing groceries; pick up the alphabet soup and place it in the basket
      - leave the other items alone and just put the alphabet soup in the basket
  pick up the bbq sauce and place it in the basket:
    synonym:
      - grab the bbq sauce and put it in the basket
      - pick up the barbecue sauce and drop it into the basket
    paraphrase:
      - take the bottle of bbq sauce and put it inside the basket
      - the bbq sauce should end up in the basket
    context:
      - we are packing for a barbecue; pick up the bbq sauce and place it in the basket
      - leave everything else on the floor and just put the bbq sauce in the basket
  pick up the butter and place it in the basket:
    synonym:
      - grab the butter and put it in the basket
      - pick up the box of butter and drop it into the basket
    paraphrase:
      - take the butter and put it inside the basket
      - the butter should end up in the basket
    context:
      - we are packing groceries; pick up the butter and place it in the basket
      - leave the other items alone and just put the butter in the basket
  pick up the chocolate pudding and place it in the basket:
    synonym:
      - grab the chocolate pudding and put it in the basket
      - pick up the box of chocolate pudding and drop it into the basket
    paraphrase:
      - take the chocolate pudding and put it inside the basket
      - the chocolate pudding should end up in the basket
    context:
      - dessert is packed last; pick up the chocolate pudding and place it in the basket
      - leave the other items alone and just put the chocolate pudding in the basket
  pick up the cream cheese and place it in the basket:
    synonym:
      - grab the cream cheese and put it in the basket
      - pick up the box of cream cheese and drop it into the basket
    paraphrase:
      - take the cream cheese and put it inside the basket
      - the cream cheese should end up in the basket
    context:
      - we are packing breakfast items; pick up the cream cheese and place it in the basket
      - leave the other items alone and just put the cream cheese in the basket
  pick up the ketchup and place it in the basket:
    synonym:
      - grab the ketchup and put it in the basket
      - pick up the bottle of ketchup and drop it into the basket
    paraphrase:
      - take the ketchup and put it inside the basket
      - the ketchup should end up in the basket
    context:
      - we are packing for a picnic; pick up the ketchup and place it in the basket
      - leave the other items alone and just put the ketchup in the basket
  pick up the milk and place it in the basket:
    synonym:
      - grab the milk and put it in the basket
      - pick up the carton of milk and drop it into the basket
    paraphrase:
      - take the milk and put it inside the basket
      - the milk should end up in the basket
    context:
      - we are packing breakfast items; pick up the milk and place it in the basket
      - leave the other items alone and just put the milk in the basket
  pick up the orange juice and place it in the basket:
    synonym:
      - grab the orange juice and put it in the basket
      - pick up the carton of orange juice and drop it into the basket
    paraphrase:
      - take the orange juice and put it inside the basket
      - the orange juice should end up in the basket
    context:
      - we are packing breakfast items; pick up the orange juice and place it in the basket
      - leave the other items alone and just put the orange juice in the basket
  pick up the salad dressing and place it in the basket:
    synonym:
      - grab the salad dressing and put it in the basket
      - pick up the bottle of salad dressing and drop it into the basket
    paraphrase:
      - take the salad dressing and put it inside the basket
      - the salad dressing should end up in the basket
    context:
      - we are packing for a picnic; pick up the salad dressing and place it in the basket
      - leave the other items alone and just put the salad dressing in the basket
  pick up the tomato sauce and place it in the basket:
    synonym:
      - grab the tomato sauce and put it in the basket
      - pick up the can of tomato sauce and drop it into the basket
    paraphrase:
      - take the tomato sauce and put it inside the basket
      - the tomato sauce should end up in the basket
    context:
      - we are packing ingredients for pasta; pick up the tomato sauce and place it in the basket
      - leave the other items alone and just put the tomato sauce in the basket
goal:
  open the middle drawer of the cabinet:
    synonym:
      - pull open the middle drawer of the cabinet
      - open the center drawer of the cupboard
    paraphrase:
      - the cabinet's middle drawer should be opened
      - pull the middle drawer of the cabinet out
    context:
      - we need something from inside the cabinet, so open the middle drawer of the cabinet
      - leave the top and bottom drawers closed and open the middle drawer of the cabinet
  open the top drawer and put the bowl inside:
    synonym:
      - pull open the top drawer and place the bowl in it
      - open the upper drawer and put the bowl inside
    paraphrase:
      - first open the top drawer, then put the bowl into it
      - the bowl should go inside the top drawer once you have opened it
    context:
      - time to store the dishes; open the top drawer and put the bowl inside
      - the bowl belongs in the cabinet, so open the top drawer and put the bowl inside
  push the plate to the front of the stove:
    synonym:
      - slide the plate to the front of the stove
      - push the dish in front of the stove
    paraphrase:
      - move the plate by pushing it until it is in front of the stove
      - the plate should be pushed over to the front of the stove
    context:
      - we are about to serve from the stove; push the plate to the front of the stove
      - keep the plate on the table and push it to the front of the stove
  put the bowl on the plate:
    synonym:
      - place the bowl on the plate
      - set the bowl on the dish
    paraphrase:
      - the bowl should be placed on top of the plate
      - pick the bowl up and set it down on the plate
    context:
      - to set the table for dinner, put the bowl on the plate
      - the plate is empty; please put the bowl on the plate
  put the bowl on the stove:
    synonym:
      - place the bowl on the stove
      - set the bowl on the cooktop
    paraphrase:
      - the bowl should be placed on top of the stove
      - pick the bowl up and set it down on the stove
    context:
      - we are going to warm up the soup, so put the bowl on the stove
      - the stove is off; please put the bowl on the stove
  put the bowl on top of the cabinet:
    synonym:
      - place the bowl on top of the cabinet
      - set the bowl on top of the cupboard
    paraphrase:
      - the bowl should be placed on the top of the cabinet
      - pick the bowl up and set it down on top of the cabinet
    context:
      - to clear the table, put the bowl on top of the cabinet
      - the table is crowded; please put the bowl on top of the cabinet
  put the cream cheese in the bowl:
    synonym:
      - place the cream cheese in the bowl
      - put the box of cream cheese into the bowl
    paraphrase:
      - the cream cheese should go inside the bowl
      - pick up the cream cheese and drop it into the bowl
    context:
      - we are gathering ingredients; put the cream cheese in the bowl
      - the bowl is for the breakfast items, so put the cream cheese in the bowl
  put the wine bottle on the rack:
    synonym:
      - place the wine bottle on the rack
      - set the bottle of wine on the wine rack
    paraphrase:
      - the wine bottle should be placed on the rack
      - pick up the wine bottle and set it on the rack
    context:
      - the wine should be stored properly, so put the wine bottle on the rack
      - after dinner the wine goes away; please put the wine bottle on the rack
  put the wine bottle on top of the cabinet:
    synonym:
      - place the wine bottle on top of the cabinet
      - set the bottle of wine on top of the cupboard
    paraphrase:
      - the wine bottle should be placed on the top of the cabinet
      - pick up the wine bottle and set it down on top of the cabinet
    context:
      - keep the wine out of the way and put the wine bottle on top of the cabinet
      - the table needs to be cleared, so put the wine bottle on top of the cabinet
  turn on the stove:
    synonym:
      - switch on the stove
      - turn the cooktop on
    paraphrase:
      - the stove should be turned on
      - twist the stove's knob to switch it on
    context:
      - it is time to start cooking, so turn on the stove
      - leave everything else where it is and turn on the stove
long:
  turn on the stove and put the moka pot on it:
    synonym:
      - switch on the stove and place the moka pot on it
      - turn the cooktop on and set the moka pot on it
    paraphrase:
      - first turn the stove on, then put the moka pot on top of it
      - the moka pot should sit on the stove, and the stove should be on
    context:
      - we want some coffee; turn on the stove and put the moka pot on it
      - to make espresso, turn on the stove and put the moka pot on it
  put the black bowl in the bottom drawer of the cabinet and close it:
    synonym:
      - place the black bowl in the lowest drawer of the cabinet and shut it
      - put the dark bowl into the bottom drawer of the cupboard and close it
    paraphrase:
      - the black bowl goes into the cabinet's bottom drawer, which should then be closed
      - first put the black bowl inside the bottom drawer of the cabinet, then close that drawer
    context:
      - time to put the dishes away; put the black bowl in the bottom drawer of the cabinet and close it
      - the bowl is clean now, so put the black bowl in the bottom drawer of the cabinet and close it
  put the yellow and white mug in the microwave and close it:
    synonym:
      - place the yellow and white mug in the microwave and shut it
      - put the yellow-and-white cup into the microwave and close it
    paraphrase:
      - the yellow and white mug goes into the microwave, and then the microwave should be closed
      - first put the yellow and white mug inside the microwave, then close the microwave door
    context:
      - the coffee has gone cold; put the yellow and white mug in the microwave and close it
      - to reheat the drink, put the yellow and white mug in the microwave and close it
  put both moka pots on the stove:
    synonym:
      - place both moka pots on the stove
      - set the two moka pots on the cooktop
    paraphrase:
      - each of the two moka pots should be placed on the stove
      - move the two moka pots onto the stove, one after the other
    context:
      - we are making coffee for a crowd, so put both moka pots on the stove
      - get ready to brew; put both moka pots on the stove
  put both the alphabet soup and the cream cheese box in the basket:
    synonym:
      - place both the alphabet soup and the cream cheese box in the basket
      - put the can of alphabet soup and the box of cream cheese into the basket
    paraphrase:
      - the alphabet soup and the cream cheese box should both end up in the basket
      - put the alphabet soup in the basket, and then the cream cheese box as well
    context:
      - we are packing groceries; put both the alphabet soup and the cream cheese box in the basket
      - leave the other items alone and put both the alphabet soup and the cream cheese box in the basket
  put both the alphabet soup and the tomato sauce in the basket:
    synonym:
      - place both the alphabet soup and the tomato sauce in the basket
      - put the can of alphabet soup and the can of tomato sauce into the basket
    paraphrase:
      - the alphabet soup and the tomato sauce should both end up in the basket
      - put the alphabet soup in the basket, and then the tomato sauce as well
    context:
      - we are packing groceries; put both the alphabet soup and the tomato sauce in the basket
      - leave the other items alone and put both the alphabet soup and the tomato sauce in the basket
  put both the cream cheese box and the butter in the basket:
    synonym:
      - place both the cream cheese box and the butter in the basket
      - put the box of cream cheese and the butter into the basket
    paraphrase:
      - the cream cheese box and the butter should both end up in the basket
      - put the cream cheese box in the basket, and then the butter as well
    context:
      - we are packing breakfast items; put both the cream cheese box and the butter in the basket
      - leave the other items alone and put both the cream cheese box and the butter in the basket
  put the white mug on the left plate and put the yellow and white mug on the right plate:
    synonym:
      - place the white mug on the left plate and place the yellow and white mug on the right plate
      - set the white cup on the left dish and the yellow-and-white cup on the right dish
    paraphrase:
      - the white mug belongs on the left plate and the yellow and white mug on the right plate
      - first put the white mug onto the left plate, then put the yellow and white mug onto the right plate
    context:
      - we are setting the table for two; put the white mug on the left plate and put the yellow and white mug on the right plate
      - each guest gets a mug, so put the white mug on the left plate and put the yellow and white mug on the right plate
  put the white mug on the plate and put the chocolate pudding to the right of the plate:
    synonym:
      - place the white mug on the plate and place the chocolate pudding to the right of the plate
      - set the white cup on the dish and put the chocolate pudding just to the right of the dish
    paraphrase:
      - the white mug belongs on the plate, and the chocolate pudding goes to the right of the plate
      - first put the white mug onto the plate, then put the chocolate pudding just to the right of it
    context:
      - we are setting up dessert; put the white mug on the plate and put the chocolate pudding to the right of the plate
      - to arrange the snack, put the white mug on the plate and put the chocolate pudding to the right of the plate
  pick up the book and place it in the back compartment of the caddy:
    synonym:
      - grab the book and put it in the back compartment of the caddy
      - pick up the book and place it in the rear section of the caddy
    paraphrase:
      - take the book and put it into the caddy's back compartment
      - the book should end up in the back compartment of the caddy
    context:
      - the desk needs tidying; pick up the book and place it in the back compartment of the caddy
      - leave everything else on the desk and put the book in the back compartment of the caddy
